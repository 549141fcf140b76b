"""`vsbench doctor`: is this machine ready (torch, rendering, robosuite, weights)?"""

from __future__ import annotations

import argparse
import json


def cmd_doctor(args: argparse.Namespace) -> int:
    from vsbench import doctor

    checks = doctor.run_checks()
    if args.json:
        print(json.dumps([check.__dict__ for check in checks], indent=2, default=str))
    else:
        for check in checks:
            mark = {"ok": "ok  ", "warn": "warn", "fail": "FAIL"}[check.status]
            print(f"[{mark}] {check.name}: {check.detail}")
    return 1 if any(check.status == "fail" for check in checks) else 0


def add_commands(commands: argparse._SubParsersAction) -> None:
    doctor = commands.add_parser("doctor", help="check torch, rendering, robosuite, weights")
    doctor.add_argument("--json", action="store_true", help="machine-readable output")
    doctor.set_defaults(handler=cmd_doctor)

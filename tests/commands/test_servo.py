"""``vsbench servo``: output, files, and one-line errors with exit code 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vsbench.cli import Parser
from vsbench.errors import VsbenchError


def servo_main(argv: list[str]) -> int:
    """Parse and run like ``vsbench.cli.main`` does, with the servo command added."""
    from vsbench.commands.servo import add_commands

    parser = Parser(prog="vsbench")
    add_commands(parser.add_subparsers(dest="command", required=True))
    try:
        args = parser.parse_args(argv)
        return args.handler(args)
    except VsbenchError as exc:
        print(f"vsbench: error: {exc}")
        return exc.exit_code


BASE = ["servo", "--method", "oracle", "--episodes", "2", "--steps", "4", "--size", "32"]


def test_json_summary_and_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, plots = tmp_path / "run.json", tmp_path / "plots"
    code = servo_main([*BASE, "--json", "--out", str(out), "--plots", str(plots)])
    assert code == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["method"] == "oracle" and shown["scenario"] == "proximal"
    assert shown["summary"]["n"] == 2 and "traces" not in shown["episodes"][0]
    stored = json.loads(out.read_text())
    assert len(stored["episodes"][0]["traces"]["pe"]) == 5
    assert sorted(p.name for p in plots.iterdir()) == [
        "convergence-domain.png",
        "episode-000.png",
        "episode-001.png",
    ]
    assert stored["commands"] == ["pose"]
    assert (plots / "episode-000.png").read_bytes()[:4] == b"\x89PNG"


def test_workers_do_not_change_the_run(tmp_path: Path) -> None:
    traces = []
    for workers in ("1", "2"):
        out = tmp_path / f"run-{workers}.json"
        assert servo_main([*BASE, "--workers", workers, "--out", str(out)]) == 0
        traces.append(json.loads(out.read_text())["episodes"])
    assert traces[0] == traces[1]


def test_text_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert servo_main([*BASE, "--scenario", "distal", "--gain", "2"]) == 0
    text = capsys.readouterr().out
    assert "method oracle, scenario distal (uniform starts), 2 episodes × 4 steps, λ 2" in text
    assert (
        "final PE" in text and "mean 95 % CI [" in text and "converged 0% (95 % CI 0%–0%)" in text
    )


def test_mixture_starts_are_nearer_than_uniform_ones(capsys: pytest.CaptureFixture[str]) -> None:
    starts = {}
    for kind in ("uniform", "mixture"):
        assert servo_main([*BASE, "--episodes", "8", "--starts", kind, "--json"]) == 0
        shown = json.loads(capsys.readouterr().out)
        assert shown["starts"] == kind
        starts[kind] = shown["summary"]["start_pe"]["median"]
    assert starts["mixture"] < starts["uniform"]


def test_custom_ranges(capsys: pytest.CaptureFixture[str]) -> None:
    code = servo_main([*BASE, "--scenario", "tx=0.1:0.1", "--range", "tz=-0.01:0.01", "--json"])
    assert code == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["scenario"] == "custom" and shown["ranges"]["tx"] == [0.1, 0.1]
    assert shown["ranges"]["tz"] == [-0.01, 0.01] and shown["ranges"]["ty"] == [0.0, 0.0]


def test_perturbed_replays_the_episodes_in_the_perturbed_scene(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = {}
    for extra in ([], ["--perturbed"]):
        out = tmp_path / f"run{len(runs)}.json"
        assert servo_main([*BASE, "--workers", "1", "--out", str(out), *extra]) == 0
        runs[bool(extra)] = json.loads(out.read_text())
    assert "scenario proximal perturbed (uniform starts)" in capsys.readouterr().out
    plain, perturbed = runs[False], runs[True]
    assert perturbed["perturbed"] and not plain["perturbed"]
    assert "perturbation" in perturbed["scene"] and len(perturbed["perturbation"]) == 2
    starts = [[e["start_offset"] for e in run["episodes"]] for run in (plain, perturbed)]
    assert starts[0] == starts[1]
    # The oracle looks at no image: the same episodes end where they did.
    assert [e["final_pe"] for e in plain["episodes"]] == [
        e["final_pe"] for e in perturbed["episodes"]
    ]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--scenario", "tx=0.1:-0.1"], "range tx=0.1:-0.1: min 0.1 is above max -0.1"),
        (["--range", "rz=0.2:0.1"], "min 0.2 is above max 0.1"),
        (["--gain", "0"], "servo gain (λ) must be a positive number, got 0.0"),
        (["--gain", "-1"], "servo gain (λ) must be a positive number"),
        (["--scenario", "proximl"], "unknown offset preset 'proximl'; did you mean proximal?"),
        (["--option", "noise=0.1"], "method oracle has no option 'noise'"),
        (["--checkpoint", "/nonexistent/run"], "checkpoint /nonexistent/run does not exist"),
        (["--workers", "0"], "--workers must be a positive integer, got '0'"),
        (["--workers", "-3"], "--workers must be a positive integer, got '-3'"),
        (["--starts", "gauss"], "argument --starts: invalid choice: 'gauss'"),
        (
            ["--scene", "ur10e", "--perturbed"],
            "--perturbed: scene ur10e has no perturbed variant",
        ),
    ],
)
def test_bad_input_is_one_line_with_exit_code_2(
    extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert servo_main([*BASE, *extra]) == 2
    shown = capsys.readouterr().out.strip()
    assert message in shown and "\n" not in shown


def test_unknown_method_names_the_close_ones(capsys: pytest.CaptureFixture[str]) -> None:
    assert servo_main(["servo", "--method", "oracel"]) == 2
    assert "unknown method 'oracel'; did you mean oracle" in capsys.readouterr().out


def test_the_summary_names_lost_steps_and_their_first_reason(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Asked for more matches than ORB finds at 32², every step is lost, never an exception.
    argv = ["servo", "--method", "pbvs_features", "--episodes", "2", "--steps", "3", "--size", "32"]
    assert servo_main([*argv, "--option", "min_matches=100000"]) == 0
    lines = capsys.readouterr().out.splitlines()
    lost = [line for line in lines if line.startswith("  lost ")]
    assert len(lost) == 1, lines
    assert lost[0].startswith("  lost      100% of the steps, in 2 episodes (episode 0: ")
    assert not any(line.startswith(("  failed ", "  blocked ")) for line in lines)
    assert lines[-1].endswith(" s") and "episode-steps/s" in lines[-1]  # still the last line

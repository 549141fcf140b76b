"""Argument types shared by the command groups."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def positive_int(flag: str) -> Callable[[str], int]:
    """An argparse ``type`` for ``flag`` that takes a positive integer written as one."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value <= 0 or str(value) != text.strip().lstrip("+"):
            raise argparse.ArgumentTypeError(f"{flag} must be a positive integer, got '{text}'")
        return value

    return parse


def non_negative_int(flag: str) -> Callable[[str], int]:
    """An argparse ``type`` for ``flag`` that takes an integer >= 0 written as one."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = -1
        if value < 0 or str(value) != text.strip().lstrip("+"):
            raise argparse.ArgumentTypeError(f"{flag} must be an integer >= 0, got '{text}'")
        return value

    return parse

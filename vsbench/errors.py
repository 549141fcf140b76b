"""Exceptions that the command line turns into one-line messages."""

from __future__ import annotations


class VsbenchError(Exception):
    """A failure with a message fit to show a user as it is (exit code 1)."""

    exit_code = 1


class UsageError(VsbenchError):
    """Bad input from the user: a name, value, file or field that is not allowed (exit code 2)."""

    exit_code = 2


class UnknownNameError(UsageError, LookupError):
    """A name that no registry holds."""

    def __str__(self) -> str:  # LookupError would quote the message
        return str(self.args[0]) if self.args else ""


class PluginError(VsbenchError):
    """A plugin that failed to import or to register its objects."""


def did_you_mean(value: str, allowed: list[str]) -> str:
    """``"; did you mean X?"`` with the closest of ``allowed`` to ``value``, or ``""``."""
    import difflib

    close = difflib.get_close_matches(value, allowed, n=1)
    return f"; did you mean {close[0]}?" if close else ""


def unknown_choice(what: str, value: str, allowed: list[str]) -> UsageError:
    """The one-line error for a value that is not one of ``allowed``, with the closest one:
    ``unknown profile 'quik'; did you mean quick? (allowed: smoke, quick, paper)``."""
    hint = did_you_mean(value, allowed)
    return UsageError(f"unknown {what} '{value}'{hint} (allowed: {', '.join(allowed)})")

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

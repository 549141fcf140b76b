"""vsbench's own one-line notices on the user's terminal (stderr), each shown once a process.

Library warnings and chatter stay out of the terminal; what a user needs to know (random init
instead of ImageNet weights, a plugin that registered nothing) arrives as one line here.
"""

from __future__ import annotations

import sys

_shown: set[str] = set()


def notice(message: str) -> None:
    """Print ``vsbench: MESSAGE`` to stderr, once per distinct message in this process."""
    if message in _shown:
        return
    _shown.add(message)
    print(f"vsbench: {message}", file=sys.stderr, flush=True)


def forget() -> None:
    """Forget what was shown, so that each notice prints again (tests use this)."""
    _shown.clear()

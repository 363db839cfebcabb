"""Error fixes worded for the caller: Python calls for library users, commands and flags for the ``frame`` CLI.

Library errors say how to fix the problem. A Python user needs ``MemoryStore(root).scene_ids()``; a shell user needs
``frame memory scenes --memory ROOT``. Errors that name a fix build it with :func:`fix`, which returns the CLI
wording while the ``frame`` command runs (the CLI wraps every command in :func:`cli_wording`) and the Python
wording otherwise. The choice is a context variable, so a library call made outside the CLI is never affected.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar

_CLI: ContextVar[bool] = ContextVar("frame_cli_wording", default=False)


def in_cli() -> bool:
    """True while a ``frame`` CLI command runs (errors are worded with commands and flags)."""
    return _CLI.get()


def fix(python: str, cli: str) -> str:
    """The fix worded for the caller: ``cli`` while the ``frame`` CLI runs, else ``python``."""
    return cli if _CLI.get() else python


@contextlib.contextmanager
def cli_wording(enabled: bool = True) -> Iterator[None]:
    """Word error fixes for the CLI (``enabled``) or for Python (``not enabled``) inside the block."""
    token = _CLI.set(enabled)
    try:
        yield
    finally:
        _CLI.reset(token)


__all__ = ["cli_wording", "fix", "in_cli"]

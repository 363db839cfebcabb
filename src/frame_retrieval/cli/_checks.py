"""Checks of CLI arguments made before a command does any work: output folders, input limits, the bind address.

Each check ends the command with ``Error: ...`` (exit code 2) through :func:`frame_retrieval.cli.common.fail`, with
a message that names the option, what is wrong and what to do; nothing is written before it passes.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from frame_retrieval.cli.common import fail
from frame_retrieval.limits import InputLimits, LimitSettingError


def out_dir_problem(path: Path, option: str = "--out") -> str | None:
    """Why ``path`` cannot be (or become) an output folder, or None when it can.

    Looks at the path itself and its nearest existing ancestor: a file in the way, a folder that is not writable.
    """
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            return f"{option} {p} is a file; give a folder (it is created when absent)"
        if not os.access(p, os.W_OK | os.X_OK):
            return f"{option} {p}: the folder is not writable by you (permission denied); choose a folder you can write to"
        return None
    parent = p.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return (
            f"{option} {p}: {parent} is a file, so no folder can be made under it; choose a path whose parent "
            "folders are folders"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        return (
            f"{option} {p}: cannot create it, because {parent} is not writable by you (permission denied); "
            "choose a folder you can write to"
        )
    return None


def check_out_dir(path: Path | None, option: str = "--out") -> None:
    """End the command when ``path`` cannot be an output folder (see :func:`out_dir_problem`)."""
    if path is None:
        return
    problem = out_dir_problem(path, option)
    if problem:
        fail(problem + ".")


def check_memory_out(out: str, option: str = "--out") -> None:
    """End the command when ``out`` cannot receive a memory: a ``postgresql://`` URL passes (the server answers for
    itself); an SQLite file path (``*.db``, ``*.sqlite``, ``*.sqlite3``) needs a writable folder to live in; any
    other path must be (or become) a writable folder, which then holds ``memory.db``."""
    from frame_retrieval.memory.db import SQLITE_SUFFIXES, is_postgres_location

    if is_postgres_location(out):
        return
    p = Path(out)
    if p.suffix in SQLITE_SUFFIXES and not p.is_dir():
        problem = out_dir_problem(p.absolute().parent, option)
        if p.exists() and not os.access(p, os.W_OK):
            problem = f"{option} {p}: the file is not writable by you (permission denied); choose a file you can write"
    else:
        problem = out_dir_problem(p, option)
    if problem:
        fail(problem + ".")


def os_error_message(exc: OSError) -> str:
    """One readable line for an OSError: ``"<path>: permission denied"`` instead of ``[Errno 13] ...``."""
    what = (exc.strerror or str(exc)).rstrip(".")
    what = what[:1].lower() + what[1:]
    where = exc.filename if exc.filename is not None else ""
    return f"{where}: {what}" if where else what


def limits_from_options(**options: Any) -> InputLimits:
    """:meth:`InputLimits.from_env` with the non-None CLI options on top; a bad value ends the command."""
    try:
        return InputLimits.from_env(**options)
    except LimitSettingError as exc:
        fail(str(exc))


def check_host(host: str, option: str = "--host") -> None:
    """End the command when ``host`` cannot be an address or name to bind to (empty, blank, spaces, a URL)."""
    if not host or not host.strip():
        fail(f"{option} must be an address or host name to listen on (e.g. 127.0.0.1 or 0.0.0.0); got {host!r}.")
    if any(c.isspace() for c in host) or "/" in host or host.count(":") == 1:
        fail(
            f"{option} {host!r} is not an address or host name (no spaces, scheme, port or path); e.g. 127.0.0.1, "
            "::1 or 0.0.0.0. Give the port with --port."
        )

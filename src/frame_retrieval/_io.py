"""Atomic file writes shared by every module that stores something (memory, protocol, probes, results, caches).

A file is written to a temporary name in the same folder, flushed and fsynced, then moved into place with
``os.replace``; on any error the temporary file is removed and the error re-raised, so a reader sees either the
old file or the new one, never a torn one.

Permissions follow the umask, as a plain ``open(path, "w")`` and ``mkdir`` would: a new file gets
``0o666 & ~umask`` (0644 under the usual umask 022), a file that is replaced keeps its mode, and a new folder gets
``0o777 & ~umask`` (0755). ``tempfile`` alone would leave every file 0600 and every temp folder 0700, so colleagues
could not read results written under a shared umask.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from pathlib import Path


def current_umask() -> int:
    """The process umask (read from ``/proc/self/status`` where it exists, so it is never changed, even briefly)."""
    with contextlib.suppress(OSError, ValueError):
        m = re.search(r"^Umask:\s*([0-7]+)", Path("/proc/self/status").read_text(), re.MULTILINE)
        if m:
            return int(m.group(1), 8)
    mask = os.umask(0o022)  # no /proc: the classic read (set, then restore)
    os.umask(mask)
    return mask


def frame_home() -> Path:
    """The folder frame-retrieval keeps what it builds in (worlds, protocols, unpacked models): ``$FRAME_HOME``, else
    ``~/.cache/frame-retrieval``."""
    return Path(os.environ.get("FRAME_HOME", Path.home() / ".cache" / "frame-retrieval"))


def new_file_mode(path: str | os.PathLike[str] | None = None) -> int:
    """The mode ``open(path, "w")`` would leave: an existing file's own mode, else ``0o666 & ~umask``."""
    if path is not None:
        with contextlib.suppress(OSError):
            return os.stat(path).st_mode & 0o7777
    return 0o666 & ~current_umask()


def new_dir_mode() -> int:
    """The mode ``mkdir`` gives a new folder: ``0o777 & ~umask``."""
    return 0o777 & ~current_umask()


def make_temp_dir(prefix: str, suffix: str, dir: str | os.PathLike[str]) -> Path:
    """``tempfile.mkdtemp`` in ``dir`` (same file system, for a later ``os.replace``), with the umask's folder mode
    instead of mkdtemp's 0700."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=dir))
    os.chmod(tmp, new_dir_mode())
    return tmp


def temp_file_for(path: str | os.PathLike[str]) -> tuple[int, str]:
    """A temporary file beside ``path`` (``(fd, name)`` as ``tempfile.mkstemp``) with the mode the final file
    should get (:func:`new_file_mode`), for writers that ``os.replace`` it onto ``path``."""
    p = Path(path)
    mode = new_file_mode(p)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        os.fchmod(fd, mode)
    except BaseException:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return fd, tmp


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path. The file's mode follows the umask (module doc)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = temp_file_for(p)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` (``\\n`` line ends) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))

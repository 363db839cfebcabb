"""A tiny on-disk JSON cache (one file per key, atomic writes), shared by the LLM client and its users."""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)


def stable_hash(obj: Any) -> str:
    """SHA-256 (hex) of ``obj`` serialised as canonical JSON (sorted keys, no whitespace)."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


def default_cache_dir() -> Path:
    """``$FRAME_LLM_CACHE_DIR``, else ``$XDG_CACHE_HOME/frame-retrieval/llm``, else ``~/.cache/frame-retrieval/llm``."""
    env = os.environ.get("FRAME_LLM_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "frame-retrieval" / "llm"


class JsonCache:
    """Key -> JSON value, stored as ``<root>/<namespace>/<key[:2]>/<key>.json``.

    Keys are hex digests (see :func:`stable_hash`). A corrupt file is treated as a miss and overwritten.
    """

    def __init__(self, root: str | os.PathLike[str], namespace: str = "default") -> None:
        self.root = Path(root) / namespace

    def _path(self, key: str) -> Path:
        if not key or any(c not in "0123456789abcdef" for c in key):
            raise ValueError(f"Cache keys must be lower-case hex digests; got {key!r}.")
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> Any | None:
        """The stored value, or None on a miss (or an unreadable entry)."""
        path = self._path(key)
        try:
            with path.open("r", encoding="utf-8") as f:
                return json.load(f)
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError) as exc:
            logger.warning("ignoring unreadable cache entry %s: %s", path, exc)
            return None

    def put(self, key: str, value: Any) -> Path:
        """Store ``value`` (JSON-serialisable) atomically (temp file then ``os.replace``)."""
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        from frame_retrieval._io import temp_file_for

        fd, tmp = temp_file_for(path)  # mode from the umask, as open() would
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(value, f, ensure_ascii=False, indent=1, sort_keys=True)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def __contains__(self, key: str) -> bool:
        return self._path(key).exists()

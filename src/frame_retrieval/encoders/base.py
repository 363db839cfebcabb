"""The text-encoder protocol and helpers shared by every encoder.

Nothing here imports torch, sentence-transformers or transformers: the heavy libraries are imported inside the
encoder classes (:mod:`.sentence`, :mod:`.siglip`) and fail with an install hint when missing.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Protocol, runtime_checkable

import numpy as np

from frame_retrieval._deps import install_hint
from frame_retrieval._deps import require as _require

logger = logging.getLogger(__name__)

INSTALL_HINT = install_hint("encoders")

#: Files that do not change what a model computes and are left out of its fingerprint.
_FINGERPRINT_SKIP = {"README.md", ".gitattributes", ".gitignore"}
#: Files up to this size are hashed whole; larger ones (weights) by their size plus first and last chunk.
_FULL_HASH_LIMIT = 1 << 20
_CHUNK = 1 << 20


class EncoderError(ValueError):
    """A user-facing encoder problem: a bad spec, a missing or malformed model folder, bad inputs."""


@runtime_checkable
class TextEncoder(Protocol):
    """Anything that turns texts into l2-normalised float32 vectors.

    Attributes:
        name: a stable id of the encoder *and its weights*, e.g. ``"minilm:all-MiniLM-L6-v2@3f2a91c0"``; embedding
            caches and result files are keyed by it, so two encoders with the same name must give the same vectors.
        dim: the embedding dimension.
    """

    name: str
    dim: int

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        """Encode ``texts`` into ``[n_texts, dim]`` float32 rows of unit l2 norm (``[0, dim]`` for no texts)."""
        ...


def require(module: str) -> ModuleType:
    """Import ``module`` or fail with the encoders install hint.

    Raises:
        ImportError: when the module is not installed (the message says how to install it).
    """
    return _require(module, "encoders", "the text and image encoders")


def set_offline_env() -> None:
    """Make the Hugging Face libraries work offline (``HF_HUB_OFFLINE=1``, ``TRANSFORMERS_OFFLINE=1``).

    Only sets variables the user has not set. Loading always uses local folders with ``local_files_only=True`` as
    well, so the network is never touched even if the libraries were imported before this ran.
    """
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")


def l2_normalize(x: np.ndarray) -> np.ndarray:
    """Row-normalise ``x`` (``[n, d]``) to unit l2 norm as float32; all-zero rows stay zero."""
    x = np.asarray(x, dtype=np.float32)
    if x.ndim != 2:
        raise EncoderError(f"Expected a 2-d array [n, d] of embeddings, got shape {x.shape}.")
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    return np.ascontiguousarray(x / np.maximum(norms, np.float32(1e-12)), dtype=np.float32)


def check_texts(texts: Sequence[str]) -> list[str]:
    """Validate that ``texts`` is a sequence of strings (not one bare string) and return it as a list."""
    if isinstance(texts, str):
        raise EncoderError(
            "encode() takes a sequence of texts, got a single string; wrap it in a list: encode([text])."
        )
    out = list(texts)
    for i, t in enumerate(out):
        if not isinstance(t, str):
            raise EncoderError(f"encode() takes strings; item {i} is {type(t).__name__}: {t!r}.")
    return out


def progress_enabled(progress: bool) -> bool:
    """Whether to report progress at all (a bar on a terminal, plain lines in a log: ``frame_retrieval._progress``)."""
    from frame_retrieval._progress import progress_mode

    return progress_mode(bool(progress)) != "off"


def folder_fingerprint(path: str | Path, length: int = 8) -> str:
    """A short content hash of a model folder, stable across machines and copies.

    Every file (recursively, sorted by relative path, skipping README/.git*) contributes its relative path and size;
    files up to 1 MiB contribute their whole content, larger files (weights) their first and last MiB. This is
    cheap even for a 1.3 GB BGE-large folder and changes whenever configs, vocabularies or weights change.

    Returns:
        the first ``length`` hex digits of the sha1.
    """
    root = Path(path)
    h = hashlib.sha1()
    files = sorted(p for p in root.rglob("*") if p.is_file() and not _skip(p.relative_to(root)))
    for p in files:
        rel = p.relative_to(root).as_posix()
        size = p.stat().st_size
        h.update(f"{rel}\0{size}\0".encode())
        with p.open("rb") as f:
            if size <= _FULL_HASH_LIMIT:
                h.update(f.read())
            else:
                h.update(f.read(_CHUNK))
                f.seek(size - _CHUNK)
                h.update(f.read(_CHUNK))
    return h.hexdigest()[:length]


def _skip(rel: Path) -> bool:
    parts = rel.parts
    return rel.name in _FINGERPRINT_SKIP or any(part.startswith(".") for part in parts)


def slug(text: str, max_len: int = 40) -> str:
    """A filesystem-safe form of ``text`` (for folder names)."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")
    return s[:max_len] or "x"


class HashingTextEncoder:
    """A tiny deterministic bag-of-words encoder (numpy only): for tests and smoke runs, not for results.

    Each lower-cased word token is hashed (sha1) to a signed bucket of a ``dim``-dimensional vector; the sum is
    l2-normalised. Texts sharing words have positive cosine; it has no notion of synonyms.
    """

    def __init__(self, dim: int = 64) -> None:
        if not isinstance(dim, int) or dim < 2:
            raise EncoderError(f"HashingTextEncoder dim must be an integer >= 2, got {dim!r}.")
        self.dim = dim
        self.name = f"hashing:{dim}"

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        """Encode ``texts`` into ``[n_texts, dim]`` float32 unit rows (an empty text gives a zero row)."""
        items = check_texts(texts)
        out = np.zeros((len(items), self.dim), dtype=np.float32)
        for i, text in enumerate(items):
            for tok in re.findall(r"[a-z0-9]+", text.lower()):
                d = hashlib.sha1(tok.encode()).digest()
                j = int.from_bytes(d[:4], "little") % self.dim
                out[i, j] += 1.0 if d[4] & 1 else -1.0
        return l2_normalize(out)

    def __repr__(self) -> str:
        return f"HashingTextEncoder(dim={self.dim})"

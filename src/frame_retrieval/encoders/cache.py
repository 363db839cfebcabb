"""An on-disk embedding cache keyed by (encoder name, sha1 of the text), so re-encoding the same texts is free.

Layout (one folder per encoder name under the cache root)::

    <root>/<slug of encoder name>-<sha1(name)[:10]>/
        index.json                      {"format", "version", "encoder", "dim", "shards": [...],
                                         "entries": {sha1(text): [shard index, row]}}
        shard-<16 hex>.safetensors      "embeddings": float32 [n_rows, dim]; metadata: encoder, keys (JSON list)

Every file is written to a temporary name and moved into place with ``os.replace`` (shard first, then the
index), so a crash leaves at worst an unused shard, never a broken index. Texts are keyed by the sha1 of their
UTF-8 bytes, exactly (no normalisation). The cache trusts the encoder name: an encoder whose weights change must
change its name (the library's encoders put a fingerprint of their model files in it). Concurrent writers to one
cache folder do not corrupt it but may drop each other's new entries (those texts are simply encoded again).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval._io import atomic_write_bytes
from frame_retrieval.encoders.base import EncoderError, TextEncoder, check_texts, slug

logger = logging.getLogger(__name__)

CACHE_FORMAT = "frame-embedding-cache"
CACHE_VERSION = 1
_ARRAY = "embeddings"


def text_key(text: str) -> str:
    """The cache key of ``text``: the sha1 hex digest of its UTF-8 bytes."""
    return hashlib.sha1(text.encode("utf-8")).hexdigest()


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    atomic_write_bytes(path, data)


class EmbeddingCache:
    """Embeddings of texts on disk, per encoder name.

    Args:
        root: the cache folder (created on first write).

    Attributes:
        hits: texts served from the cache by :func:`cached_encode` (unique texts), since this object was made.
        misses: texts :func:`cached_encode` had to encode.
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).expanduser()
        if self.root.exists() and not self.root.is_dir():
            raise EncoderError(
                f"The embedding cache path '{self.root}' is a file; pass a folder (it is created if missing)."
            )
        self.hits = 0
        self.misses = 0
        self._indexes: dict[str, dict[str, Any]] = {}
        self._shards: dict[tuple[str, str], np.ndarray] = {}

    # ---------------------------------------------------------------- layout
    def encoder_dir(self, encoder_name: str) -> Path:
        """The folder holding ``encoder_name``'s shards and index."""
        digest = hashlib.sha1(encoder_name.encode("utf-8")).hexdigest()[:10]
        return self.root / f"{slug(encoder_name)}-{digest}"

    def _read_index(self, encoder_name: str) -> dict[str, Any]:
        path = self.encoder_dir(encoder_name) / "index.json"
        if not path.is_file():
            return {
                "format": CACHE_FORMAT,
                "version": CACHE_VERSION,
                "encoder": encoder_name,
                "dim": None,
                "shards": [],
                "entries": {},
            }
        try:
            index = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise EncoderError(
                f"The embedding cache index '{path}' is unreadable ({exc}). Delete the folder '{path.parent}' to "
                "rebuild this encoder's cache."
            ) from exc
        problems = []
        if not isinstance(index, dict) or index.get("format") != CACHE_FORMAT:
            problems.append(f"format is not '{CACHE_FORMAT}'")
        elif index.get("version") != CACHE_VERSION:
            problems.append(f"version {index.get('version')!r} is not {CACHE_VERSION}")
        elif index.get("encoder") != encoder_name:
            problems.append(f"it belongs to encoder {index.get('encoder')!r}, not {encoder_name!r}")
        elif not isinstance(index.get("entries"), dict) or not isinstance(index.get("shards"), list):
            problems.append("entries/shards are missing")
        if problems:
            raise EncoderError(
                f"The embedding cache index '{path}' is invalid: {'; '.join(problems)}. Delete the folder "
                f"'{path.parent}' to rebuild this encoder's cache."
            )
        return index

    def _index(self, encoder_name: str) -> dict[str, Any]:
        if encoder_name not in self._indexes:
            self._indexes[encoder_name] = self._read_index(encoder_name)
        return self._indexes[encoder_name]

    def _shard(self, encoder_name: str, shard: str) -> np.ndarray:
        key = (encoder_name, shard)
        if key not in self._shards:
            from safetensors.numpy import load_file

            path = self.encoder_dir(encoder_name) / shard
            try:
                arr = load_file(str(path))[_ARRAY]
            except Exception as exc:
                raise EncoderError(
                    f"The embedding cache shard '{path}' is missing or unreadable ({type(exc).__name__}: {exc}). "
                    f"Delete the folder '{path.parent}' to rebuild this encoder's cache."
                ) from exc
            self._shards[key] = arr
        return self._shards[key]

    # -------------------------------------------------------------- queries
    def dim(self, encoder_name: str) -> int | None:
        """The stored dimension for ``encoder_name`` (None when nothing is cached for it)."""
        d = self._index(encoder_name).get("dim")
        return int(d) if d is not None else None

    def count(self, encoder_name: str) -> int:
        """How many texts are cached for ``encoder_name``."""
        return len(self._index(encoder_name)["entries"])

    def contains(self, encoder_name: str, text: str) -> bool:
        """Whether ``text`` is cached for ``encoder_name``."""
        return text_key(text) in self._index(encoder_name)["entries"]

    def get_many(self, encoder_name: str, texts: Sequence[str]) -> list[np.ndarray | None]:
        """The cached vector (``[dim]`` float32) of each text, or None where it is not cached."""
        index = self._index(encoder_name)
        entries: dict[str, list[int]] = index["entries"]
        shards: list[str] = index["shards"]
        out: list[np.ndarray | None] = []
        for text in check_texts(texts):
            hit = entries.get(text_key(text))
            if hit is None:
                out.append(None)
                continue
            shard_i, row = int(hit[0]), int(hit[1])
            if not 0 <= shard_i < len(shards):
                raise EncoderError(
                    f"The embedding cache of '{encoder_name}' refers to shard {shard_i}, which its index does not list. "
                    f"Delete the folder '{self.encoder_dir(encoder_name)}' to rebuild it."
                )
            arr = self._shard(encoder_name, shards[shard_i])
            if not 0 <= row < arr.shape[0]:
                raise EncoderError(
                    f"The embedding cache of '{encoder_name}' refers to row {row} of '{shards[shard_i]}', which has "
                    f"{arr.shape[0]} rows. Delete the folder '{self.encoder_dir(encoder_name)}' to rebuild it."
                )
            out.append(arr[row])
        return out

    # --------------------------------------------------------------- writes
    def put_many(self, encoder_name: str, texts: Sequence[str], vectors: np.ndarray) -> int:
        """Store ``vectors`` (``[n_texts, dim]``) for ``texts``; texts already cached are skipped.

        Returns:
            how many new rows were written.

        Raises:
            EncoderError: shape mismatch, non-finite values, or a dimension other than the one already cached.
        """
        items = check_texts(texts)
        vecs = np.asarray(vectors, dtype=np.float32)
        if vecs.ndim != 2 or vecs.shape[0] != len(items):
            raise EncoderError(f"put_many needs vectors of shape [{len(items)}, dim], got {vecs.shape}.")
        if not np.isfinite(vecs).all():
            raise EncoderError(f"put_many got NaN or infinite values for encoder '{encoder_name}'; nothing was cached.")
        # Re-read the index from disk so entries written by another process meanwhile are kept.
        self._indexes.pop(encoder_name, None)
        index = self._index(encoder_name)
        if index["dim"] is not None and int(index["dim"]) != vecs.shape[1]:
            raise EncoderError(
                f"The embedding cache holds {index['dim']}-d vectors for encoder '{encoder_name}', got "
                f"{vecs.shape[1]}-d ones. Two different encoders share a name; give them distinct names."
            )
        entries: dict[str, list[int]] = index["entries"]
        keys: list[str] = []
        rows: list[int] = []
        seen: set[str] = set()
        for i, text in enumerate(items):
            k = text_key(text)
            if k in entries or k in seen:
                continue
            seen.add(k)
            keys.append(k)
            rows.append(i)
        if not keys:
            return 0
        from safetensors.numpy import save

        block = np.ascontiguousarray(vecs[rows])
        shard = "shard-" + hashlib.sha1("\n".join([encoder_name, *keys]).encode()).hexdigest()[:16] + ".safetensors"
        edir = self.encoder_dir(encoder_name)
        data = save({_ARRAY: block}, metadata={"encoder": encoder_name, "keys": json.dumps(keys)})
        _atomic_write_bytes(edir / shard, data)
        if shard not in index["shards"]:
            index["shards"].append(shard)
        shard_i = index["shards"].index(shard)
        for row, k in enumerate(keys):
            entries[k] = [shard_i, row]
        index["dim"] = int(vecs.shape[1])
        _atomic_write_bytes(edir / "index.json", json.dumps(index, separators=(",", ":")).encode("utf-8"))
        self._shards[(encoder_name, shard)] = block
        logger.debug("cached %d new vectors for %s in %s", len(keys), encoder_name, shard)
        return len(keys)

    def __repr__(self) -> str:
        return f"EmbeddingCache('{self.root}')"


def cached_encode(
    encoder: TextEncoder,
    texts: Sequence[str],
    cache: EmbeddingCache | None,
    batch_size: int = 128,
    progress: bool = False,
) -> np.ndarray:
    """Encode ``texts`` with ``encoder``, taking what ``cache`` already holds and encoding only the rest.

    Duplicate texts are encoded once. With ``cache=None`` this is ``encoder.encode`` with de-duplication.

    Returns:
        ``[n_texts, encoder.dim]`` float32, row ``i`` for ``texts[i]``.
    """
    items = check_texts(texts)
    unique = list(dict.fromkeys(items))
    found: list[np.ndarray | None] = cache.get_many(encoder.name, unique) if cache is not None else [None] * len(unique)
    if cache is not None:
        cached_dim = cache.dim(encoder.name)
        if cached_dim is not None and cached_dim != encoder.dim:
            raise EncoderError(
                f"The embedding cache '{cache.root}' holds {cached_dim}-d vectors under the name '{encoder.name}', "
                f"but that encoder gives {encoder.dim}-d ones. Delete '{cache.encoder_dir(encoder.name)}'."
            )
    missing = [t for t, v in zip(unique, found, strict=True) if v is None]
    if missing:
        new = encoder.encode(missing, batch_size=batch_size, progress=progress)
        new = np.asarray(new, dtype=np.float32)
        if new.shape != (len(missing), encoder.dim):
            raise EncoderError(
                f"Encoder '{encoder.name}' returned shape {new.shape} for {len(missing)} texts, "
                f"expected {(len(missing), encoder.dim)}."
            )
        if cache is not None:
            cache.put_many(encoder.name, missing, new)
        fresh = dict(zip(missing, new, strict=True))
    else:
        fresh = {}
    if cache is not None:
        cache.hits += len(unique) - len(missing)
        cache.misses += len(missing)
        logger.info("%s: %d cached, %d encoded", encoder.name, len(unique) - len(missing), len(missing))
    by_text = {t: (v if v is not None else fresh[t]) for t, v in zip(unique, found, strict=True)}
    out = np.zeros((len(items), encoder.dim), dtype=np.float32)
    for i, t in enumerate(items):
        out[i] = by_text[t]
    return out

"""Text and image encoders behind one protocol, plus an on-disk embedding cache.

- :class:`TextEncoder`: ``name`` (stable id incl. a fingerprint of the weights), ``dim``,
  ``encode(texts) -> [n, dim]`` float32, l2-normalised rows.
- :class:`MiniLMEncoder`: the bundled all-MiniLM-L6-v2 (384-d), the default everywhere.
- :class:`SentenceTransformerEncoder`: any local sentence-transformers folder (e.g. BGE-large-en-v1.5, 1024-d).
- :class:`SiglipEncoder`: SigLIP text and image towers from a local folder; ``.text_encoder()`` is a TextEncoder.
- :func:`load_text_encoder`: ``None``/``"minilm"`` or a path.
- :class:`EmbeddingCache` and :func:`cached_encode`: encode only what is not cached yet.

Importing this package imports numpy only; torch, sentence-transformers and transformers are imported when an
encoder is built, and fail with :class:`frame_retrieval._deps.MissingDependencyError`, whose message gives the
pip lines for the ``encoders`` extra (CPU torch first; from a checkout and from a package index).
"""

from __future__ import annotations

from frame_retrieval.encoders.base import (
    INSTALL_HINT,
    EncoderError,
    HashingTextEncoder,
    TextEncoder,
    folder_fingerprint,
    l2_normalize,
)
from frame_retrieval.encoders.cache import EmbeddingCache, cached_encode, text_key
from frame_retrieval.encoders.loader import ALLOWED_SPECS, load_text_encoder
from frame_retrieval.encoders.sentence import MiniLMEncoder, SentenceTransformerEncoder, minilm_path
from frame_retrieval.encoders.siglip import SiglipEncoder, SiglipTextEncoder

__all__ = [
    "ALLOWED_SPECS",
    "INSTALL_HINT",
    "EmbeddingCache",
    "EncoderError",
    "HashingTextEncoder",
    "MiniLMEncoder",
    "SentenceTransformerEncoder",
    "SiglipEncoder",
    "SiglipTextEncoder",
    "TextEncoder",
    "cached_encode",
    "folder_fingerprint",
    "l2_normalize",
    "load_text_encoder",
    "minilm_path",
    "text_key",
]

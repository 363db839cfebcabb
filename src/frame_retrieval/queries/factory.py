"""Build a query decomposer by name: the backend factory (``"lexicon"``, ``"target"``, ``"llm"``, ``"oracle"``).

Apart from :mod:`frame_retrieval.queries.base` because every backend imports ``base`` (for
:class:`~frame_retrieval.queries.base.Decomposition`); the factory imports the chosen backend lazily, so importing it
costs nothing and no module imports one that imports it back.
"""

from __future__ import annotations

import difflib
from typing import Any

from frame_retrieval.queries.base import Decomposer

BACKENDS: tuple[str, ...] = ("lexicon", "target", "llm", "oracle")


def list_decomposers() -> tuple[str, ...]:
    """The registered backend names."""
    return BACKENDS


def get_decomposer(name: str, **config: Any) -> Decomposer:
    """Build a decomposer by name.

    Args:
        name: ``"lexicon"`` (embedded default, offline), ``"target"`` (the lexicon with target-phrase rules for free
            descriptions, offline), ``"llm"`` (OpenAI-compatible endpoint) or ``"oracle"``
            (a composition name -> weight 1.0 on its attributes).
        **config: passed to the backend's constructor (e.g. ``base_url``, ``model``, ``cache_dir`` for ``"llm"``).

    Raises:
        ValueError: for an unknown name, with a close-match suggestion and the valid names.
    """
    if name == "lexicon":
        from frame_retrieval.queries.lexicon import LexiconDecomposer

        return LexiconDecomposer(**config)
    if name == "target":
        from frame_retrieval.queries.target import TargetDecomposer

        return TargetDecomposer(**config)
    if name == "llm":
        from frame_retrieval.queries.llm_backend import LLMDecomposer

        return LLMDecomposer(**config)
    if name == "oracle":
        from frame_retrieval.queries.oracle import OracleDecomposer

        return OracleDecomposer(**config)
    close = difflib.get_close_matches(str(name), BACKENDS, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ValueError(f"Unknown decomposer {name!r}.{hint} Available: {', '.join(BACKENDS)}.")

"""The oracle decomposer: the ground-truth decomposition of a composition (for analysis, ``frame-oracle-*``).

``decompose("wood_table")`` puts weight 1.0 on every required attribute of the composition
(:data:`frame_retrieval.vocab.COMPOSITION_BY_NAME`). It separates decomposition error from readout error.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from frame_retrieval.queries.base import Decomposition
from frame_retrieval.vocab import COMPOSITION_BY_NAME


class OracleDecomposer:
    """Weight 1.0 on a composition's attributes; the "query" is the composition name."""

    name = "oracle"

    def decompose(self, text: str) -> Decomposition:
        """Decompose a composition name (e.g. ``"large_metal_storage_furniture"``).

        Raises:
            ValueError: when ``text`` is not one of the 60 composition names (with a close-match suggestion).
        """
        key = text.strip()
        comp = COMPOSITION_BY_NAME.get(key) or COMPOSITION_BY_NAME.get(key.lower().replace(" ", "_").replace("-", "_"))
        if comp is None:
            close = difflib.get_close_matches(key, list(COMPOSITION_BY_NAME), n=3)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise ValueError(
                f"Unknown composition {text!r} for the oracle decomposer.{hint} "
                f"It takes one of the {len(COMPOSITION_BY_NAME)} composition names (frame_retrieval.vocab.COMPOSITIONS), "
                "not free text; use --backend lexicon or llm for free text."
            )
        return Decomposition(weights={a: 1.0 for a in comp.attributes}, backend=self.name)

    def decompose_many(self, texts: Iterable[str]) -> list[Decomposition]:
        """Decompose several composition names, in order."""
        return [self.decompose(t) for t in texts]

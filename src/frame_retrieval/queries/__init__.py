"""Query decomposition: query text -> sparse attribute weights ``w(q)`` over the 47-attribute vocabulary.

Backends behind one :class:`Decomposer` protocol, built with :func:`get_decomposer`:

* ``"lexicon"``: the embedded default (deterministic, offline, numpy-free phrase matching);
* ``"llm"``: any OpenAI-compatible chat endpoint, with the paper's decomposition rules (appendix A);
* ``"oracle"``: a composition name -> weight 1.0 on its attributes (analysis only).

Example::

    from frame_retrieval.queries import get_decomposer
    d = get_decomposer("lexicon").decompose("a table crafted from timber, preferably not metal")
    d.weights     # {'cat_table': 1.0, 'mat_wood': 1.0}
    d.exclusions  # {'mat_metal': 0.8}
"""

from __future__ import annotations

from frame_retrieval.queries.base import NOTE_NOTHING_RECOGNISED, NOTE_ONLY_EXCLUSIONS, Decomposer, Decomposition
from frame_retrieval.queries.factory import BACKENDS, get_decomposer, list_decomposers
from frame_retrieval.queries.lexicon import LexiconDecomposer, lexicon_decompose, tokenize
from frame_retrieval.queries.oracle import OracleDecomposer

__all__ = [
    "BACKENDS",
    "NOTE_NOTHING_RECOGNISED",
    "NOTE_ONLY_EXCLUSIONS",
    "Decomposer",
    "Decomposition",
    "LexiconDecomposer",
    "OracleDecomposer",
    "get_decomposer",
    "lexicon_decompose",
    "list_decomposers",
    "tokenize",
]

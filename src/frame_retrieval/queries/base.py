"""The decomposition result, the :class:`Decomposer` protocol and the backend registry.

A decomposition maps a query text to sparse attribute weights ``w(q)`` over the 47-attribute vocabulary
(:data:`frame_retrieval.vocab.ATTRIBUTES`), following the paper's scale: 1.0 required, 0.7-0.9 strongly
preferred, 0.3-0.5 weakly preferred, irrelevant attributes omitted. ``exclusions`` (negated attributes) are our
extension; the score rule applies them as ``1 - s_a`` with their weight and is unchanged when there are none.

This module is numpy-free and imports no backend (the backends import it); the factory that builds a backend by
name, :func:`frame_retrieval.queries.factory.get_decomposer`, lives apart so that no import runs in a circle.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from frame_retrieval.vocab import ATTRIBUTE_INDEX, ATTRIBUTES

NOTE_NOTHING_RECOGNISED = "no recognised attribute"
NOTE_ONLY_EXCLUSIONS = "only exclusions; no attribute is required"


def _check_weights(kind: str, weights: Mapping[str, float]) -> None:
    for name, w in weights.items():
        if name not in ATTRIBUTE_INDEX:
            close = difflib.get_close_matches(str(name), ATTRIBUTES, n=3)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise ValueError(f"Decomposition {kind} has unknown attribute {name!r}.{hint} Only vocabulary attributes are allowed.")
        if isinstance(w, bool) or not isinstance(w, int | float) or math.isnan(w) or not (0.0 < float(w) <= 1.0):
            raise ValueError(f"Decomposition {kind}[{name!r}] must be a number in (0, 1]; got {w!r}.")


def _ordered(weights: Mapping[str, float]) -> dict[str, float]:
    """Weights in vocabulary order, as floats (deterministic JSON)."""
    return {a: float(weights[a]) for a in sorted(weights, key=ATTRIBUTE_INDEX.__getitem__)}


@dataclass(frozen=True)
class Decomposition:
    """The attribute weights of one query.

    Attributes:
        weights: vocabulary attribute -> weight in (0, 1] (the paper's ``w(q)``); only attributes the query states.
        exclusions: vocabulary attribute -> weight in (0, 1] for negated attributes ("not metal"); our extension.
        unknown: words or keys outside the vocabulary (dropped, reported here): attribute keys an LLM backend
            returned, or target nouns and material words the lexicon read but cannot map (e.g. "vase").
        note: a human-readable remark, e.g. ``"no recognised attribute"`` when ``weights`` is empty.
        backend: the name of the decomposer that made it (``"lexicon"``, ``"llm"``, ``"oracle"``).
    """

    weights: dict[str, float] = field(default_factory=dict)
    exclusions: dict[str, float] = field(default_factory=dict)
    unknown: list[str] = field(default_factory=list)
    note: str = ""
    backend: str = ""

    def __post_init__(self) -> None:
        _check_weights("weights", self.weights)
        _check_weights("exclusions", self.exclusions)
        # canonical order (vocabulary order) so equal decompositions serialise identically
        object.__setattr__(self, "weights", _ordered(self.weights))
        object.__setattr__(self, "exclusions", _ordered(self.exclusions))
        object.__setattr__(self, "unknown", list(self.unknown))

    @property
    def is_empty(self) -> bool:
        """True when no attribute is required or excluded (nothing to rank by)."""
        return not self.weights and not self.exclusions

    @property
    def attributes(self) -> tuple[str, ...]:
        """Every attribute the decomposition uses (weights, then exclusions), in vocabulary order."""
        return tuple(self.weights) + tuple(a for a in self.exclusions if a not in self.weights)

    def to_json(self) -> dict[str, Any]:
        """``{"weights": {...}, "exclusions": {...}, "unknown": [...], "note": ..., "backend": ...}``."""
        return {
            "weights": dict(self.weights),
            "exclusions": dict(self.exclusions),
            "unknown": list(self.unknown),
            "note": self.note,
            "backend": self.backend,
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> Decomposition:
        """Inverse of :meth:`to_json` (validates every field)."""
        allowed = {"weights", "exclusions", "unknown", "note", "backend"}
        extra = set(obj) - allowed
        if extra:
            raise ValueError(f"Unexpected decomposition field(s) {sorted(extra)}; allowed: {sorted(allowed)}.")
        return cls(
            weights=dict(obj.get("weights", {})),
            exclusions=dict(obj.get("exclusions", {})),
            unknown=list(obj.get("unknown", [])),
            note=str(obj.get("note", "")),
            backend=str(obj.get("backend", "")),
        )


@runtime_checkable
class Decomposer(Protocol):
    """Maps a query text to a :class:`Decomposition`. One scene-independent call per query."""

    name: str

    def decompose(self, text: str) -> Decomposition:
        """Decompose one query."""
        ...

    def decompose_many(self, texts: Iterable[str]) -> list[Decomposition]:
        """Decompose several queries, in order."""
        ...

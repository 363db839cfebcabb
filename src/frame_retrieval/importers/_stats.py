"""Label statistics every importer prints: which families are labelled, how many positives each attribute has."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

from frame_retrieval.memory.model import ObjectNode
from frame_retrieval.vocab import FAMILIES, FAMILY_OF


@dataclass
class LabelCounts:
    """Running label counts over imported objects.

    Attributes:
        in_vocabulary / with_super / with_material: objects with a known positive fine category, a known positive
            super category, and any known material label.
    """

    in_vocabulary: int = 0
    with_super: int = 0
    with_material: int = 0
    known: Counter[str] = field(default_factory=Counter)  # family -> known (object, attribute) cells
    cells: Counter[str] = field(default_factory=Counter)  # family -> all (object, attribute) cells
    pos: Counter[str] = field(default_factory=Counter)  # attribute -> known positives

    def add(self, objects: Iterable[ObjectNode]) -> None:
        for o in objects:
            self.in_vocabulary += any(o.labels.get(a) for a in FAMILIES["fine_category"])
            self.with_super += any(o.labels.get(a) for a in FAMILIES["super_category"])
            self.with_material += any(a in o.labels for a in FAMILIES["material"])
            for a, v in o.labels.items():
                self.known[FAMILY_OF[a]] += 1
                self.pos[a] += int(v)
            for fam, attrs in FAMILIES.items():
                self.cells[fam] += len(attrs)

    def labelled_share(self) -> dict[str, float]:
        """family -> share of (object, attribute) cells whose label is known."""
        return {f: round(self.known[f] / self.cells[f], 6) if self.cells[f] else 0.0 for f in FAMILIES}

    def positives(self) -> dict[str, int]:
        """attribute -> known positives, in vocabulary order."""
        return {a: self.pos[a] for attrs in FAMILIES.values() for a in attrs}

"""The scene memory data model: objects, their arrays, edges and rooms.

A :class:`Scene` is what a robot remembers of one house: a list of :class:`ObjectNode` (metadata), a dict of
named per-object arrays (``"visual"``: ``[n_objects, d_vis]``, ``"text"``: ``[n_objects, d_text]``, cached probe
scores, ...), and :class:`Edge` relations between objects. Row ``i`` of every array belongs to ``objects[i]``.

Attribute labels are three-valued: an attribute absent from ``ObjectNode.labels`` is *unknown*; present, it is
``True`` (positive) or ``False`` (negative). The embedded world labels every attribute; real data often cannot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frame_retrieval.vocab import ATTRIBUTE_INDEX, ATTRIBUTES, N_ATTRIBUTES


@dataclass
class ObjectNode:
    """One object of a scene memory.

    Attributes:
        object_id: unique within the scene.
        asset_id: the underlying 3D asset (shared across scenes; drives the asset-disjoint split).
        category: the raw category label of the source (HSSD ``main_category``, ProcTHOR objectType, ...).
        labels: attribute -> True/False; attributes not present are unknown.
        center: bbox centre (x, y, z) in metres, z up.
        size: bbox extent (x, y, z) in metres, z up.
        room: the id of the room the object is in, or None.
        caption: the full (six-field) caption, "" when none.
        short_caption: a short form (the caption's Type field), "" when none.
        extra: free-form source metadata (product name, material names, ...), JSON-serialisable.
    """

    object_id: str
    asset_id: str
    category: str
    labels: dict[str, bool] = field(default_factory=dict)
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    room: str | None = None
    caption: str = ""
    short_caption: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def has(self, attribute: str) -> bool:
        """True when the object is a known positive for ``attribute``."""
        return self.labels.get(attribute, False) is True


@dataclass(frozen=True)
class Edge:
    """A relation ``subject relation object`` between two object ids (e.g. ``("o12", "on", "o3")``)."""

    subject: str
    relation: str
    object: str


@dataclass(frozen=True)
class Room:
    """A room: id and type (``"living_room"``, ``"bedroom"``, ...)."""

    room_id: str
    room_type: str


@dataclass
class Scene:
    """One scene memory.

    Attributes:
        scene_id: unique id of the scene.
        objects: the object nodes; row i of every array is ``objects[i]``.
        arrays: name -> float32 array ``[n_objects, d]`` (e.g. ``"visual"``, ``"text"``; probe score caches use
            names starting with ``"cache."`` and describe their columns in ``meta["caches"]``).
        edges: relations between objects of this scene.
        rooms: the scene's rooms.
        meta: free-form JSON-serialisable metadata (source, world name/seed/version, ``synthetic`` flag, ...).
    """

    scene_id: str
    objects: list[ObjectNode] = field(default_factory=list)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    edges: list[Edge] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_objects(self) -> int:
        return len(self.objects)

    @property
    def object_ids(self) -> list[str]:
        return [o.object_id for o in self.objects]

    def index_of(self, object_id: str) -> int:
        """Row index of ``object_id``; KeyError when absent."""
        for i, o in enumerate(self.objects):
            if o.object_id == object_id:
                return i
        raise KeyError(f"Scene {self.scene_id!r} has no object {object_id!r}.")

    def label_matrix(self) -> np.ndarray:
        """Labels as ``[n_objects, 47]`` int8: 1 positive, 0 negative, -1 unknown (columns in vocabulary order)."""
        out = np.full((self.n_objects, N_ATTRIBUTES), -1, dtype=np.int8)
        for i, o in enumerate(self.objects):
            for a, v in o.labels.items():
                out[i, ATTRIBUTE_INDEX[a]] = 1 if v else 0
        return out

    def array(self, name: str) -> np.ndarray:
        """The named array ``[n_objects, d]``; a clear KeyError lists the names present."""
        if name not in self.arrays:
            have = ", ".join(sorted(self.arrays)) or "none"
            raise KeyError(f"Scene {self.scene_id!r} has no array {name!r} (it has: {have}).")
        return self.arrays[name]

    def neighbours(self, object_id: str, limit: int | None = None) -> list[tuple[str, str]]:
        """(relation, other object id) pairs for edges whose subject is ``object_id``, in stored order."""
        out = [(e.relation, e.object) for e in self.edges if e.subject == object_id]
        return out if limit is None else out[:limit]


__all__ = ["ATTRIBUTES", "Edge", "ObjectNode", "Room", "Scene"]

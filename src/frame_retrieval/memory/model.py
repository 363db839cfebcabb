"""The scene memory data model: objects, their arrays, edges and rooms.

A :class:`Scene` is what a robot remembers of one house: a list of :class:`ObjectNode` (metadata), a dict of
named per-object arrays (``"visual"``: ``[n_objects, d_vis]``, ``"text"``: ``[n_objects, d_text]``, cached probe
scores, ...), and :class:`Edge` relations between objects. Row ``i`` of every array belongs to ``objects[i]``.

Attribute labels are three-valued: an attribute absent from ``ObjectNode.labels`` is *unknown*; present, it is
``True`` (positive) or ``False`` (negative). The embedded world labels every attribute; real data often cannot.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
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

    # ------------------------------------------------------------------ incremental editing
    def add_objects(self, nodes: Sequence[ObjectNode], rows: Mapping[str, np.ndarray]) -> range:
        """Append ``nodes`` and their array rows, in place.

        Args:
            nodes: the new objects, appended after the existing ones in the given order.
            rows: array name -> ``[len(nodes), d]`` rows for the new objects. Every array the scene already has
                (``"cache.*"`` arrays included) must be given, with the same number of columns ``d``; the rows are
                cast to the existing array's dtype. A name the scene does not have yet is only allowed while the
                scene has no objects (otherwise the existing objects would have no row in it).

        Returns:
            The row indices of the new objects (``range(old_n, old_n + len(nodes))``).

        Raises:
            ValueError: a duplicate or clashing object id, a missing/extra array, or a wrong row shape. The scene is
                unchanged when this is raised. Rooms and edges are not checked here; the store validates them on save.
        """
        nodes = list(nodes)
        existing = set(self.object_ids)
        new_ids = [n.object_id for n in nodes]
        seen: set[str] = set()
        for oid in new_ids:
            if oid in existing:
                raise ValueError(
                    f"Scene {self.scene_id!r}: object id {oid!r} is already in the scene; object ids must be unique (use a new id, or remove_objects first)."
                )
            if oid in seen:
                raise ValueError(
                    f"Scene {self.scene_id!r}: object id {oid!r} appears twice among the new objects; object ids must be unique."
                )
            seen.add(oid)
        missing = sorted(set(self.arrays) - set(rows))
        if missing:
            raise ValueError(
                f"Scene {self.scene_id!r}: add_objects got no rows for array(s) {missing}; every existing array needs "
                f"one row per new object (pass rows={{name: [{len(nodes)}, d] array}} for each of {sorted(self.arrays)})."
            )
        extra = sorted(set(rows) - set(self.arrays))
        if extra and self.n_objects > 0:
            raise ValueError(
                f"Scene {self.scene_id!r}: add_objects got rows for array(s) {extra} that the scene does not have; the "
                f"{self.n_objects} existing objects would have no rows in them. Add the array to the whole scene first "
                f"(scene.arrays[name] = [n_objects, d] array)."
            )
        new_arrays: dict[str, np.ndarray] = {}
        for name, block in rows.items():
            block = np.asarray(block)
            if block.ndim != 2 or block.shape[0] != len(nodes):
                raise ValueError(
                    f"Scene {self.scene_id!r}: rows for array {name!r} have shape {block.shape}; expected "
                    f"[{len(nodes)}, d] (one row per new object)."
                )
            if name in self.arrays:
                old = self.arrays[name]
                if old.ndim != 2 or block.shape[1] != old.shape[1]:
                    raise ValueError(
                        f"Scene {self.scene_id!r}: rows for array {name!r} have {block.shape[1]} columns; the array "
                        f"has shape {old.shape}, so the rows need shape [{len(nodes)}, {old.shape[1] if old.ndim == 2 else '?'}]."
                    )
                new_arrays[name] = np.concatenate([old, block.astype(old.dtype, copy=False)], axis=0)
            else:
                new_arrays[name] = np.ascontiguousarray(block, dtype=np.float32)
        start = self.n_objects
        self.objects.extend(nodes)
        self.arrays.update(new_arrays)
        return range(start, self.n_objects)

    def remove_objects(self, ids: Iterable[str]) -> np.ndarray:
        """Drop the objects ``ids``, their rows in every array and every edge that touches them, in place.

        Args:
            ids: object ids to remove (order and repeats do not matter).

        Returns:
            ``[n_kept]`` int64: the old row indices of the objects that remain, in order (so any external
            ``[n_objects, ...]`` array ``X`` follows with ``X[kept]``).

        Raises:
            KeyError: an id is not in the scene (nothing is removed then).
        """
        drop = set(ids)
        unknown = sorted(drop - set(self.object_ids))
        if unknown:
            raise KeyError(f"Scene {self.scene_id!r} has no object(s) {unknown}; nothing was removed.")
        kept = np.array([i for i, o in enumerate(self.objects) if o.object_id not in drop], dtype=np.int64)
        self.objects = [self.objects[i] for i in kept]
        self.arrays = {name: np.ascontiguousarray(arr[kept]) for name, arr in self.arrays.items()}
        self.edges = [e for e in self.edges if e.subject not in drop and e.object not in drop]
        return kept


__all__ = ["ATTRIBUTES", "Edge", "ObjectNode", "Room", "Scene"]

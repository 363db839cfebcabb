"""Import a Hydra / Spark-DSG scene graph (its JSON export) as one scene memory (``frame import spark-dsg``).

Spark-DSG writes a dynamic scene graph as ``{"nodes": [...], "edges": [...], "layer_ids": [...], ...}``. Each node is
``{"id": <64-bit NodeSymbol>, "layer": <int> or [layer, partition], "attributes": {"type": ..., ...}}``; the symbol
packs a character and an index (``'O' << 56 | 3`` is object ``O(3)``). Object nodes
(``"type": "ObjectNodeAttributes"``) carry an axis-aligned ``bounding_box`` (``min``/``max``, or ``dimensions`` and
``world_P_center``), an integer ``semantic_label`` and a colour, but **no text**. Rooms are
``RoomNodeAttributes`` nodes; places ``PlaceNodeAttributes``. Edges are ``{"source", "target", "info"}`` with no
relation name; an edge between layers joins a child to its parent (object -> place -> room).

What comes from where (documented in ``docs/importers.md``):

- object id: the node symbol as text (``O3``); ``extra`` keeps the 64-bit ``dsg_id``, ``semantic_label``, ``color``;
- category: the user's label map (``--labels``: semantic label -> name, see :func:`load_label_map`); objects whose
  label the map lacks get category ``"unknown"`` and **no** category labels (unknown, not false);
- centre / size: from the bounding box (z up, as Hydra writes it); ``size_*`` labels from the size;
- caption: none (Hydra has no text); the short caption is the label name, so the ``"text"`` array encodes the names;
- room: the room reached through the object's parent place (or a direct object-room edge); room type unknown;
- edges: object-object edges as ``"connected"`` (Spark-DSG edges carry no relation); other edges are counted only.

The summary says what is missing: objects without a label-map entry (by label), no captions, no room types.
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections import Counter, defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from frame_retrieval.importers._common import check_scene_id, default_scene_id, is_number
from frame_retrieval.importers.plain_json import (
    ImportReport,
    SceneGraphFormatError,
    _Checker,
    _is_finite,
    derive_labels,
    read_json_file,
    read_text_file,
    write_import,
)
from frame_retrieval.limits import InputLimits
from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.vocab import FAMILY_OF

log = logging.getLogger(__name__)

SOURCE_NAME = "spark-dsg"
UNKNOWN_CATEGORY = "unknown"
OBJECT_TYPE = "ObjectNodeAttributes"
ROOM_TYPE = "RoomNodeAttributes"
PLACE_TYPES = ("PlaceNodeAttributes", "Place2dNodeAttributes")
#: The relation stored for an edge between two objects (Spark-DSG edges have no relation name).
OBJECT_EDGE_RELATION = "connected"

_SHAPE_FIX = (
    'a Spark-DSG export is {"nodes": [{"id", "layer", "attributes"}, ...], "edges": [{"source", '
    '"target"}, ...]}; save the graph from Hydra / spark_dsg with a .json file name'
)
_LABEL_FIX = (
    'write the label map as JSON {"5": "chair", ...}, a list [{"label": 5, "name": "chair"}, ...], '
    "a CSV with columns label,name (or id,name), or Hydra's label-space YAML with label_names "
    "(see docs/importers.md)"
)


def node_symbol(node_id: int) -> str:
    """A Spark-DSG NodeSymbol as text: ``'O' << 56 | 3`` -> ``"O3"`` (the id itself when it packs no letter)."""
    c, idx = node_id >> 56, node_id & ((1 << 56) - 1)
    return f"{chr(c)}{idx}" if 32 < c < 127 and chr(c).isalpha() else str(node_id)


# ---------------------------------------------------------------------------------------------- label map
def _label_entries(doc: Any, where: str) -> list[tuple[Any, Any]]:
    if isinstance(doc, dict) and "label_names" in doc:
        doc = doc["label_names"]
    if isinstance(doc, dict):
        return list(doc.items())
    if isinstance(doc, list):
        out = []
        for n, e in enumerate(doc):
            if not isinstance(e, dict) or "name" not in e or not ({"label", "id"} & set(e)):
                raise ValueError(
                    f'{where}: entry [{n}] is {e!r}, not {{"label": <int>, "name": <text>}}. Fix: {_LABEL_FIX}.'
                )
            out.append((e.get("label", e.get("id")), e["name"]))
        return out
    raise ValueError(f"{where}: holds a {type(doc).__name__}. Fix: {_LABEL_FIX}.")


def load_label_map(path: str | Path, limits: InputLimits | None = None) -> dict[int, str]:
    """Read a label map: semantic label (int) -> category name.

    Accepted files (by suffix):

    - ``.json``: ``{"5": "chair", ...}``, or ``[{"label": 5, "name": "chair"}, ...]``, or
      ``{"label_names": [...]}`` (Hydra's label space as JSON);
    - ``.csv``: a header with a ``label`` (or ``id``) and a ``name`` column, or two columns without a header;
    - ``.yaml`` / ``.yml``: Hydra's label-space file (``label_names: [{label: 5, name: chair}, ...]``; needs PyYAML).

    Raises:
        ValueError: the file is unreadable or an entry is not an integer label with a non-empty name (named).
    """
    p = Path(path)
    limits = limits or InputLimits.from_env()
    suffix = p.suffix.lower()
    where = f"label map {p}"
    if suffix == ".json":
        entries = _label_entries(read_json_file(p, "label map", limits, fix=_LABEL_FIX), where)
    elif suffix in (".yaml", ".yml"):
        text = read_text_file(p, "label map", limits)
        try:
            import yaml
        except ImportError:
            raise ValueError(
                f"{where}: reading YAML needs PyYAML (pip install pyyaml). Fix: install it, or convert "
                "the label_names list to JSON."
            ) from None
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ValueError(f"{where}: not valid YAML ({str(e).splitlines()[0]}). Fix: {_LABEL_FIX}.") from None
        entries = _label_entries(doc, where)
    elif suffix in (".csv", ".tsv", ".txt"):
        text = read_text_file(p, "label map", limits)
        rows = [r for r in csv.reader(io.StringIO(text), delimiter="\t" if suffix == ".tsv" else ",") if r]
        if not rows:
            raise ValueError(f"{where}: the file is empty. Fix: {_LABEL_FIX}.")
        head = [h.strip().lower() for h in rows[0]]
        key_col = next((head.index(k) for k in ("label", "id", "semantic_label") if k in head), None)
        if key_col is not None and "name" in head:
            name_col = head.index("name")
            rows = rows[1:]
        else:
            key_col, name_col = 0, 1
        entries = []
        for n, r in enumerate(rows):
            if len(r) <= max(key_col, name_col):
                raise ValueError(f"{where}: row {n + 1} {r!r} has too few columns. Fix: {_LABEL_FIX}.")
            entries.append((r[key_col].strip(), r[name_col]))
    else:
        raise ValueError(f"{where}: unknown suffix {p.suffix!r}; use .json, .csv or .yaml. Fix: {_LABEL_FIX}.")
    out: dict[int, str] = {}
    for key, name in entries:
        try:
            label = int(str(key).strip()) if not isinstance(key, bool) else None
        except ValueError:
            label = None
        if label is None:
            raise ValueError(f"{where}: {key!r} is not an integer semantic label. Fix: {_LABEL_FIX}.")
        if not isinstance(name, str) or not name.strip():
            raise ValueError(
                f"{where}: label {label} has the name {name!r}; names must be non-empty text. Fix: {_LABEL_FIX}."
            )
        if label in out and out[label] != name.strip():
            raise ValueError(
                f"{where}: label {label} is named twice ({out[label]!r} and {name.strip()!r}). "
                "Fix: keep one name per label."
            )
        out[label] = name.strip()
    if not out:
        raise ValueError(f"{where}: holds no label. Fix: {_LABEL_FIX}.")
    return out


# ---------------------------------------------------------------------------------------------- the graph
def _finite3(v: Any) -> tuple[float, float, float] | None:
    if isinstance(v, list) and len(v) == 3 and all(is_number(x) for x in v):
        try:
            out = (float(v[0]), float(v[1]), float(v[2]))
        except OverflowError:
            return None
        if all(math.isfinite(x) for x in out):
            return out
    return None


def _box(bb: Any) -> tuple[tuple[float, float, float], tuple[float, float, float]] | str:
    """(centre, size) of a Spark-DSG bounding box, or why it cannot be read."""
    if not isinstance(bb, dict):
        return "bounding_box is missing or not an object"
    if str(bb.get("type", "")).upper() == "INVALID":
        return "bounding_box has type INVALID"
    lo, hi = _finite3(bb.get("min")), _finite3(bb.get("max"))
    if lo is not None and hi is not None:
        if any(h < lo_ for lo_, h in zip(lo, hi, strict=True)):
            return f"bounding_box max {list(hi)} is below min {list(lo)}"
        center = tuple((a + b) / 2 for a, b in zip(lo, hi, strict=True))
        size = tuple(b - a for a, b in zip(lo, hi, strict=True))
    else:
        dims, c = _finite3(bb.get("dimensions")), _finite3(bb.get("world_P_center"))
        if dims is None or c is None:
            return "bounding_box has neither min/max nor dimensions/world_P_center as 3 finite numbers"
        if any(d < 0 for d in dims):
            return f"bounding_box dimensions {list(dims)} are negative"
        q = bb.get("world_R_center")
        size = dims
        if isinstance(q, dict) and all(is_number(q.get(k)) for k in "wxyz"):
            if not all(_is_finite(q[k]) for k in "wxyz"):
                return (
                    "bounding_box world_R_center has a non-finite or out-of-range value "
                    "(it must be a quaternion w, x, y, z of finite numbers)"
                )
            size = _rotated_extent(dims, (float(q["w"]), float(q["x"]), float(q["y"]), float(q["z"])))
        center = c
    if max(size) <= 0:
        return "bounding_box is a point (all extents zero)"
    return (center[0], center[1], center[2]), (size[0], size[1], size[2])


def _rotated_extent(
    dims: tuple[float, float, float], q: tuple[float, float, float, float]
) -> tuple[float, float, float]:
    """Axis-aligned extent of a box of extent ``dims`` rotated by the unit quaternion ``q`` (w, x, y, z)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    r = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )
    e = tuple(sum(abs(r[i][j]) * dims[j] for j in range(3)) for i in range(3))
    return (e[0], e[1], e[2])


def _size_labels_only(size: tuple[float, float, float], key: str) -> dict[str, bool]:
    labels = derive_labels("", size, None, None, asset_id=key)
    return {a: v for a, v in labels.items() if FAMILY_OF[a] == "size"}


def read_spark_dsg(
    path: str | Path,
    labels: Mapping[int, str] | None = None,
    scene_id: str | None = None,
    limits: InputLimits | None = None,
) -> tuple[Scene, ImportReport]:
    """Read a Spark-DSG JSON export into one :class:`Scene` (no arrays yet).

    Args:
        path: the ``.json`` file Spark-DSG's ``save`` wrote.
        labels: semantic label -> name (:func:`load_label_map`); None = every category unknown.
        scene_id: the scene's id (default: from the file name).
        limits: input size limits (default :meth:`InputLimits.from_env`).

    Raises:
        SceneGraphFormatError: the file is not a Spark-DSG graph or an object node is malformed (every problem is
            listed with its place and fix).
        InputFileError / FileNotFoundError: the file cannot be read as JSON within the limits.
    """
    p = Path(path)
    sid = check_scene_id(scene_id) if scene_id is not None else default_scene_id(p)
    limits = limits or InputLimits.from_env()
    c = _Checker(limits)
    graph = _read_graph(_load_graph(p, limits), c)
    if not graph.objects and not c.problems:
        c.err(
            p.name,
            f"has no object node (node types: {dict(graph.types)})",
            "export a graph with an objects layer (ObjectNodeAttributes nodes); nothing would be queryable",
        )
    labels = dict(labels or {})
    rooms = [Room(node_symbol(rid), UNKNOWN_CATEGORY) for rid, _ in graph.room_nodes]
    nodes, unmapped, no_label, skipped = _object_nodes(graph, sid, labels)
    kept = {int(o.extra["dsg_id"]) for o in nodes}
    edges = [
        Edge(node_symbol(s), OBJECT_EDGE_RELATION, node_symbol(t))
        for s, t in graph.edge_pairs
        if s in kept and t in kept
    ]
    if c.problems:
        raise SceneGraphFormatError(str(p), c.problems)
    if not nodes:
        why = ", ".join(f"{k} ({v})" for k, v in skipped.items())
        raise SceneGraphFormatError(
            str(p),
            [
                f"none of its {len(graph.objects)} object nodes has a usable bounding box "
                f"({why}). Fix: export the graph after Hydra has fitted object boxes"
            ],
        )
    report = ImportReport(source=SOURCE_NAME)
    report.skipped = dict(skipped)
    missing: dict[str, int] = {"caption (Hydra objects carry no text)": len(nodes)}
    if unmapped or no_label:
        missing["label-map entry"] = sum(unmapped.values()) + no_label
    report.missing = missing
    _add_notes(report, graph, labels, unmapped, no_label, nodes, rooms, edges)
    scene = Scene(
        sid,
        objects=nodes,
        edges=edges,
        rooms=rooms,
        meta={"source": SOURCE_NAME, "synthetic": False, "file": p.name, "up_axis": "z", "label_map": bool(labels)},
    )
    return scene, report


def _load_graph(p: Path, limits: InputLimits) -> dict[str, Any]:
    """The file's JSON object, refused unless it has a ``nodes`` list (and ``edges``, when given, a list).

    Raises:
        SceneGraphFormatError: not a Spark-DSG graph (what the file holds is named).
        InputLimitError: more nodes and edges than ``limits.max_elements``.
    """
    doc = read_json_file(
        p,
        "Spark-DSG file",
        limits,
        fix="pass the JSON file written by Spark-DSG (DynamicSceneGraph.save(path) with a .json name)",
    )
    if (
        not isinstance(doc, dict)
        or not isinstance(doc.get("nodes"), list)
        or not isinstance(doc.get("edges", []), list)
    ):
        got = (
            f"a JSON {type(doc).__name__}"
            if not isinstance(doc, dict)
            else f"keys {sorted(doc)[:12]}"
            if "nodes" not in doc
            else "'nodes' or 'edges' that is not a list"
        )
        raise SceneGraphFormatError(str(p), [f"not a Spark-DSG graph (found {got}). Fix: {_SHAPE_FIX}"])
    nodes_doc: list[Any] = doc["nodes"]
    if len(nodes_doc) + len(doc.get("edges", [])) > limits.max_elements:
        raise limits.refuse(
            "max_elements", f"{p}: too many nodes and edges", len(nodes_doc) + len(doc.get("edges", []))
        )
    return doc


@dataclass
class _Graph:
    """The nodes and edges of a Spark-DSG file that the import uses (node ids are the 64-bit NodeSymbols).

    Attributes:
        kinds: node id -> its attributes' ``type`` (``""`` when absent).
        types: node type -> nodes (``"(no type)"`` for ``""``), for the summary.
        objects / room_nodes: (id, attributes) of the object / room nodes, in file order.
        adj: node id -> its neighbours (edges either way).
        edge_pairs: (source, target) of every valid edge, in file order.
    """

    kinds: dict[int, str] = field(default_factory=dict)
    types: Counter[str] = field(default_factory=Counter)
    objects: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    room_nodes: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    adj: dict[int, set[int]] = field(default_factory=lambda: defaultdict(set))
    edge_pairs: list[tuple[int, int]] = field(default_factory=list)


def _read_graph(doc: Mapping[str, Any], c: _Checker) -> _Graph:
    """The :class:`_Graph` of a loaded file; malformed nodes and edges are problems in ``c`` (and left out)."""
    g = _Graph()
    for n, node in enumerate(doc["nodes"]):
        where = f"nodes[{n}]"
        if not isinstance(node, dict) or not isinstance(node.get("attributes"), dict):
            c.err(where, "must be an object with 'id', 'layer' and 'attributes' (an object)", _SHAPE_FIX)
            continue
        nid = node.get("id")
        if not isinstance(nid, int) or isinstance(nid, bool) or not 0 <= nid < 2**64:
            c.err(f"{where}.id", f"must be a 64-bit unsigned integer (a NodeSymbol), got {nid!r}", _SHAPE_FIX)
            continue
        if nid in g.kinds:
            c.err(f"{where}.id", f"{nid} ({node_symbol(nid)}) appears twice", "every node id must be unique")
            continue
        attrs = node["attributes"]
        kind = str(attrs.get("type", ""))
        g.kinds[nid] = kind
        g.types[kind or "(no type)"] += 1
        if kind == OBJECT_TYPE:
            g.objects.append((nid, attrs))
        elif kind == ROOM_TYPE:
            g.room_nodes.append((nid, attrs))
    for n, e in enumerate(doc.get("edges", [])):
        s, t = (e.get("source"), e.get("target")) if isinstance(e, dict) else (None, None)
        if not (isinstance(s, int) and isinstance(t, int)) or s not in g.kinds or t not in g.kinds:
            c.err(
                f"edges[{n}]",
                f"must join two node ids of the file, got source {s!r} and target {t!r}",
                "check that the file is complete (edges name nodes by their 'id')",
            )
            continue
        g.adj[s].add(t)
        g.adj[t].add(s)
        g.edge_pairs.append((s, t))
    return g


def _object_nodes(
    g: _Graph, sid: str, labels: Mapping[int, str]
) -> tuple[list[ObjectNode], Counter[int], int, Counter[str]]:
    """(the object nodes with a usable box, semantic label -> objects the label map lacks, objects without an
    integer label, why a box was unusable -> objects)."""
    room_ids = {rid for rid, _ in g.room_nodes}
    nodes: list[ObjectNode] = []
    unmapped: Counter[int] = Counter()
    no_label = 0
    skipped: Counter[str] = Counter()
    for nid, attrs in g.objects:
        key = node_symbol(nid)
        box = _box(attrs.get("bounding_box"))
        if isinstance(box, str):
            skipped[box] += 1
            continue
        center, size = box
        sem = attrs.get("semantic_label")
        sem = sem if isinstance(sem, int) and not isinstance(sem, bool) else None
        name = labels.get(sem) if sem is not None else None
        if sem is None:
            no_label += 1
        elif name is None:
            unmapped[sem] += 1
        category = name or UNKNOWN_CATEGORY
        obj_labels = derive_labels(category, size, None, None, asset_id=key) if name else _size_labels_only(size, key)
        room = _room_of(nid, g.adj, g.kinds, room_ids)
        extra: dict[str, Any] = {"dsg_id": nid, "semantic_label": sem}
        if isinstance(attrs.get("name"), str) and attrs["name"]:
            extra["dsg_name"] = attrs["name"]
        if isinstance(attrs.get("color"), list):
            extra["color"] = attrs["color"]
        nodes.append(
            ObjectNode(
                object_id=key,
                asset_id=f"{sid}:{key}",
                category=category,
                labels=obj_labels,
                center=center,
                size=size,
                room=node_symbol(room) if room is not None else None,
                caption="",
                short_caption=name or "",
                extra=extra,
            )
        )
    return nodes, unmapped, no_label, skipped


def _add_notes(
    report: ImportReport,
    g: _Graph,
    labels: Mapping[int, str],
    unmapped: Counter[int],
    no_label: int,
    nodes: list[ObjectNode],
    rooms: list[Room],
    edges: list[Edge],
) -> None:
    """The summary's notes: label map, captions, node types and rooms, edges by the node types they join."""
    pair_kinds: Counter[str] = Counter()
    for s, t in g.edge_pairs:
        a, b = sorted((g.kinds[s] or "?", g.kinds[t] or "?"))
        pair_kinds[f"{a.removesuffix('NodeAttributes')}-{b.removesuffix('NodeAttributes')}"] += 1
    if not labels:
        report.notes.append(
            "no label map (--labels): every category is unknown, so only size labels are set and the "
            "'text' array is not written. Pass --labels MAP (semantic label -> name)."
        )
    if unmapped:
        report.notes.append(
            "semantic labels without a label-map entry (category 'unknown', category labels left "
            "unknown): " + ", ".join(f"{k} x{v}" for k, v in sorted(unmapped.items()))
        )
    if no_label:
        report.notes.append(f"{no_label} object(s) have no integer semantic_label.")
    report.notes.append(
        f"no captions: Hydra objects carry no text; the short caption is the label name"
        f"{'' if labels else ' (none without a label map)'}, so the 'text' array encodes names only."
    )
    report.notes.append(
        f"node types: {dict(g.types)}; {len(rooms)} room(s) with unknown room types; "
        f"{sum(1 for o in nodes if o.room)} of {len(nodes)} objects placed in a room."
    )
    report.notes.append(
        f"edges: {len(edges)} object-object kept as '{OBJECT_EDGE_RELATION}'; by node types "
        + ", ".join(f"{k} {v}" for k, v in sorted(pair_kinds.items()))
        + " (others used for rooms only)."
        if pair_kinds
        else "edges: the file has none."
    )


def _room_of(nid: int, adj: Mapping[int, set[int]], kinds: Mapping[int, str], room_ids: set[int]) -> int | None:
    """The room of an object: a direct room neighbour, else the most common room of its neighbouring places."""
    direct = sorted(r for r in adj.get(nid, ()) if r in room_ids)
    if direct:
        return direct[0]
    votes: Counter[int] = Counter()
    for place in adj.get(nid, ()):
        if kinds.get(place) in PLACE_TYPES:
            votes.update(r for r in adj.get(place, ()) if r in room_ids)
    return min(votes, key=lambda r: (-votes[r], r)) if votes else None


def import_spark_dsg(
    path: str | Path,
    out: str | Path,
    labels_file: str | Path | None = None,
    scene_id: str | None = None,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    progress: bool = False,
    limits: InputLimits | None = None,
) -> ImportReport:
    """Import a Spark-DSG JSON file as one scene of the memory root at ``out``; returns the report.

    Args:
        path: the Spark-DSG ``.json`` export.
        out: memory root (empty/absent unless ``force`` or ``append``).
        labels_file: the label map (:func:`load_label_map`); None = categories unknown.
        scene_id: the scene's id (default: the file name).
        text_encoder: spec for the ``"text"`` array of the label names (None = bundled MiniLM).
    """
    limits = limits or InputLimits.from_env()
    labels = load_label_map(labels_file, limits) if labels_file is not None else None
    scene, report = read_spark_dsg(path, labels, scene_id, limits)
    return write_import(
        [scene], out, report, SOURCE_NAME, text_encoder=text_encoder, force=force, append=append, progress=progress
    )


__all__ = [
    "OBJECT_EDGE_RELATION",
    "SOURCE_NAME",
    "import_spark_dsg",
    "load_label_map",
    "node_symbol",
    "read_spark_dsg",
]

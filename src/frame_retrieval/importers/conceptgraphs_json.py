"""Import a ConceptGraphs object-JSON export (``obj_json_<suffix>.json``) as one scene (``frame import conceptgraphs``).

ConceptGraphs' ``save_obj_json`` writes one JSON object keyed ``object_1``, ``object_2``, ... whose values hold

``id`` (the object's running number), ``object_tag`` (its class name), ``object_caption`` (the consolidated VLM
caption, or null), ``bbox_extent`` and ``bbox_center`` (3 numbers each, metres, rounded to 2 decimals) and
``bbox_volume``. ``save_edge_json`` writes ``edge_json_<suffix>.json`` beside it: ``edge_<n>`` ->
``{"object_1_id", "object_2_id", "relationship", ...}`` where the ids are the objects' ``id`` values.

What comes from where (documented in ``docs/importers.md``):

- object id: the key (``object_1``); ``extra["conceptgraphs_id"]`` keeps ``id``; asset id ``<scene_id>:<key>``;
- category: ``object_tag`` (a string; a list of per-detection names gives its most frequent entry);
- centre / size: ``bbox_center`` / ``bbox_extent`` (``up_axis="y"`` maps (x, y, z) -> (x, -z, y) and the extent
  (x, y, z) -> (x, z, y)); the extent of an oriented box is taken as an axis-aligned size;
- caption: ``object_caption``; short caption: the tag; labels: category and size rules only (never captions);
- edges: the edge file's ``relationship`` between the two objects (``--edges``, or the sibling
  ``edge_json_<suffix>.json`` when the file is named ``obj_json_<suffix>.json``).

Every problem of the file is listed with its place and fix before anything is written.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from frame_retrieval.importers._common import check_scene_id, default_scene_id, detection_node, is_number, shown_number
from frame_retrieval.importers.plain_json import (
    ImportReport,
    SceneGraphFormatError,
    _Checker,
    _is_finite,
    read_json_file,
    write_import,
)
from frame_retrieval.limits import InputLimits
from frame_retrieval.memory.model import Edge, ObjectNode, Scene

log = logging.getLogger(__name__)

SOURCE_NAME = "conceptgraphs-json"
#: Fields of one object of the export; others are kept in ``extra["conceptgraphs_fields"]`` (names only).
OBJECT_FIELDS: tuple[str, ...] = ("id", "object_tag", "object_caption", "bbox_extent", "bbox_center", "bbox_volume")
OBJECT_REQUIRED: tuple[str, ...] = ("object_tag", "bbox_extent", "bbox_center")

UpAxis = Literal["z", "y"]
_Vec3 = tuple[float, float, float]


def sibling_edge_file(path: str | Path) -> Path | None:
    """``edge_json_<suffix>.json`` beside ``obj_json_<suffix>.json`` when it exists, else None."""
    p = Path(path)
    if not p.name.startswith("obj_json_"):
        return None
    cand = p.with_name("edge_json_" + p.name[len("obj_json_") :])
    return cand if cand.is_file() else None


def _tag(v: Any) -> str | None:
    if isinstance(v, str) and v.strip():
        return v.strip()
    if isinstance(v, list):
        names = [x.strip() for x in v if isinstance(x, str) and x.strip()]
        if names:
            return Counter(names).most_common(1)[0][0]
    return None


def _axes(v: tuple[float, float, float], up_axis: UpAxis, *, size: bool) -> tuple[float, float, float]:
    if up_axis == "z":
        return v
    x, y, z = v
    return (x, z, y) if size else (x, -z, y)


def read_conceptgraphs_json(
    path: str | Path,
    scene_id: str | None = None,
    edges_file: str | Path | None = None,
    up_axis: UpAxis = "z",
    limits: InputLimits | None = None,
) -> tuple[Scene, ImportReport]:
    """Read an ``obj_json`` export (and its edges) into one :class:`Scene` (no arrays yet).

    Args:
        path: the ``obj_json_<suffix>.json`` file.
        scene_id: the scene's id (default: from the file name, see :func:`default_scene_id`).
        edges_file: the ``edge_json_<suffix>.json`` file (default: the sibling of ``path`` when present).
        up_axis: the map's vertical axis.
        limits: input size limits (default :meth:`InputLimits.from_env`).

    Raises:
        SceneGraphFormatError: every problem of the file (place, what, fix).
        InputFileError / FileNotFoundError: an unreadable file (not UTF-8, too large, too deep, not JSON).
        ValueError: a bad scene id or up axis.
    """
    p = Path(path)
    sid = check_scene_id(scene_id) if scene_id is not None else default_scene_id(p)
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis must be 'z' or 'y'; got {up_axis!r}.")
    limits = limits or InputLimits.from_env()
    fix = "pass the obj_json_<suffix>.json file ConceptGraphs writes (see docs/importers.md)"
    entries = _entries(p, read_json_file(p, "ConceptGraphs object JSON", limits, fix=fix), limits)
    c = _Checker(limits)
    report = ImportReport(source=SOURCE_NAME)
    nodes, by_cg_id, other_fields, no_caption = _read_objects(entries, sid, up_axis, c)
    if len({n.object_id for n in nodes}) != len(nodes):
        c.err("keys", "two objects have the same key", "give every object its own key")
    edges = _edges_of(p, edges_file, by_cg_id, {n.object_id for n in nodes}, c, limits, report)
    if c.problems:
        raise SceneGraphFormatError(str(p), c.problems)
    if no_caption:
        report.missing["object_caption"] = no_caption
    if other_fields:
        report.notes.append("fields not read: " + ", ".join(f"{k} x{v}" for k, v in sorted(other_fields.items())))
    scene = Scene(
        sid,
        objects=nodes,
        edges=edges,
        meta={"source": SOURCE_NAME, "synthetic": False, "file": p.name, "up_axis": up_axis},
    )
    return scene, report


def _entries(p: Path, doc: Any, limits: InputLimits) -> list[tuple[str, Any]]:
    """(key, object) pairs of the export: its ``object_<n>`` keys, or ``object_1``, ... for a list."""
    if isinstance(doc, list):
        entries: list[tuple[str, Any]] = [(f"object_{i + 1}", e) for i, e in enumerate(doc)]
    elif isinstance(doc, dict):
        entries = [(str(k), v) for k, v in doc.items()]
    else:
        raise SceneGraphFormatError(
            str(p),
            [
                f"the file holds a JSON {type(doc).__name__}. Fix: an obj_json export is an object "
                '{"object_1": {"object_tag": ..., "bbox_center": [...], "bbox_extent": [...]}, ...}'
            ],
        )
    if not entries:
        raise SceneGraphFormatError(
            str(p), ["holds no object (nothing would be queryable). Fix: export a map with at least one object"]
        )
    if len(entries) > limits.max_elements:
        raise limits.refuse("max_elements", f"{p}: too many objects in one scene", len(entries))
    return entries


def _read_objects(
    entries: list[tuple[str, Any]], sid: str, up_axis: UpAxis, c: _Checker
) -> tuple[list[ObjectNode], dict[Any, str], Counter[str], int]:
    """(the usable objects' nodes, object ``id`` -> key, counts of fields not read, objects without a caption)."""
    nodes: list[ObjectNode] = []
    by_cg_id: dict[Any, str] = {}
    other_fields: Counter[str] = Counter()
    no_caption = 0
    for key, obj in entries:
        checked = _check_object(key, obj, c, by_cg_id, other_fields)
        if checked is None:
            continue
        tag, center, size, caption, cg_id = checked
        center, size = _axes(center, up_axis, size=False), _axes(size, up_axis, size=True)
        no_caption += not caption
        extra: dict[str, Any] = {"conceptgraphs_key": key}
        if cg_id is not None:
            extra["conceptgraphs_id"] = cg_id
            by_cg_id[cg_id] = key
        vol = obj.get("bbox_volume")
        if is_number(vol) and not _is_finite(vol):
            c.err(
                f"{key}.bbox_volume",
                f"is non-finite or out of range ({shown_number(vol)})",
                "give the box volume in cubic metres as a finite number (within ±1e308), or leave it out",
            )
        elif is_number(vol):
            extra["bbox_volume"] = float(vol)
        nodes.append(detection_node(sid, key, tag, center, size, caption, tag, extra))
    return nodes, by_cg_id, other_fields, no_caption


def _check_object(
    key: str, obj: Any, c: _Checker, by_cg_id: Mapping[Any, str], other_fields: Counter[str]
) -> tuple[str, _Vec3, _Vec3, str, Any] | None:
    """(tag, centre, extent, caption, ``id`` or None) of one object as in the file, or None when it is unusable.

    Problems go to ``c``; ``other_fields`` counts the fields outside :data:`OBJECT_FIELDS`.
    """
    where = f"{key}"
    if not isinstance(obj, dict):
        c.err(
            where,
            f"must be a JSON object, got {type(obj).__name__}",
            f"write each object as {{...}} with the fields {list(OBJECT_REQUIRED)}",
        )
        return None
    for f in OBJECT_REQUIRED:
        if f not in obj:
            c.err(where, f"missing required field {f!r}", f"every object needs {list(OBJECT_REQUIRED)}")
    other_fields.update(k for k in obj if k not in OBJECT_FIELDS)
    if any(f not in obj for f in OBJECT_REQUIRED):
        return None
    tag = _tag(obj["object_tag"])
    if tag is None:
        c.err(
            f"{where}.object_tag",
            f"must be a non-empty string (or a list of names), got {obj['object_tag']!r}",
            "give the object's class name",
        )
    center = c.vec3(obj["bbox_center"], f"{where}.bbox_center", size=False)
    size = c.vec3(obj["bbox_extent"], f"{where}.bbox_extent", size=True)
    cap = obj.get("object_caption")
    if cap is not None and not isinstance(cap, str):
        c.err(
            f"{where}.object_caption",
            f"must be a string or null, got {type(cap).__name__}",
            "write the caption as a JSON string",
        )
        cap = None
    cg_id = obj.get("id")
    if cg_id is not None and not (is_number(cg_id) or isinstance(cg_id, str)):
        c.err(f"{where}.id", f"must be a number or a string, got {type(cg_id).__name__}", "give the object's number")
        cg_id = None
    if cg_id is not None and cg_id in by_cg_id:
        c.err(f"{where}.id", f"{cg_id!r} is also the id of {by_cg_id[cg_id]!r}", "object ids must be unique")
    if tag is None or center is None or size is None:
        return None
    return tag, center, size, (cap or "").strip(), cg_id


def _edges_of(
    p: Path,
    edges_file: str | Path | None,
    by_cg_id: Mapping[Any, str],
    keys: set[str],
    c: _Checker,
    limits: InputLimits,
    report: ImportReport,
) -> list[Edge]:
    """The edges of ``edges_file``, else of the sibling edge file, else none (the report notes which)."""
    if edges_file is None:
        edges_file = sibling_edge_file(p)
        if edges_file is not None:
            report.notes.append(f"edges read from the sibling file {Path(edges_file).name}.")
    if edges_file is not None:
        return _read_edges(Path(edges_file), by_cg_id, keys, c, limits)
    report.notes.append("no edge file (edge_json_<suffix>.json beside the export, or --edges): no edges imported.")
    return []


def _read_edges(
    path: Path, by_cg_id: Mapping[Any, str], keys: set[str], c: _Checker, limits: InputLimits
) -> list[Edge]:
    doc = read_json_file(
        path,
        "ConceptGraphs edge JSON",
        limits,
        fix="pass the edge_json_<suffix>.json file ConceptGraphs writes, or leave --edges out",
    )
    items = list(doc.items()) if isinstance(doc, dict) else list(enumerate(doc)) if isinstance(doc, list) else None
    if items is None:
        c.err(
            path.name,
            f"the edge file holds a JSON {type(doc).__name__}",
            'it must be {"edge_0": {"object_1_id": ..., "object_2_id": ..., "relationship": ...}, ...}',
        )
        return []
    out: list[Edge] = []
    for key, e in items:
        where = f"{path.name}[{key!r}]"
        if not isinstance(e, dict):
            c.err(where, f"must be a JSON object, got {type(e).__name__}", "write each edge as {...}")
            continue
        ends: list[str | None] = []
        for f in ("object_1_id", "object_2_id"):
            v = e.get(f)
            if isinstance(v, list | dict):
                c.err(
                    f"{where}.{f}",
                    f"must be an object's id (a number or a string), got a JSON {type(v).__name__} {v!r:.60}",
                    "use the 'id' values of the obj_json file (check that both files are from the same run)",
                )
                ends.append(None)
                continue
            oid = by_cg_id.get(v) if v is not None else None
            if oid is None and isinstance(v, str) and v in keys:
                oid = v
            if oid is None:
                c.err(
                    f"{where}.{f}",
                    f"{v!r} is not the id of an object of the export",
                    "use the 'id' values of the obj_json file (check that both files are from the same run)",
                )
            ends.append(oid)
        rel = e.get("relationship")
        if not isinstance(rel, str) or not rel.strip():
            c.err(f"{where}.relationship", f"must be a non-empty string, got {rel!r}", 'e.g. "on top of"')
            continue
        if ends[0] is not None and ends[1] is not None:
            out.append(Edge(ends[0], rel.strip(), ends[1]))
    return out


def import_conceptgraphs_json(
    path: str | Path,
    out: str | Path,
    scene_id: str | None = None,
    edges_file: str | Path | None = None,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    up_axis: UpAxis = "z",
    progress: bool = False,
    limits: InputLimits | None = None,
) -> ImportReport:
    """Import an ``obj_json`` export as one scene of the memory root at ``out``; returns the report.

    Arguments as :func:`read_conceptgraphs_json`, plus the writing options of
    :func:`frame_retrieval.importers.plain_json.write_memory` (``text_encoder``, ``force``, ``append``).
    """
    scene, report = read_conceptgraphs_json(path, scene_id, edges_file, up_axis, limits)
    return write_import(
        [scene], out, report, SOURCE_NAME, text_encoder=text_encoder, force=force, append=append, progress=progress
    )


__all__ = ["SOURCE_NAME", "import_conceptgraphs_json", "read_conceptgraphs_json", "sibling_edge_file"]

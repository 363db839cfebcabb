"""Import a ConceptGraphs map (``pcd_saves/full_pcd_*.pkl.gz``) as one scene memory (``frame import conceptgraphs``).

The file is read with the restricted unpickler (:mod:`frame_retrieval.importers._restricted_pickle`): numpy arrays
and builtin containers only; the saved run configuration (``omegaconf`` / ``pathlib`` / ``typing`` / ``argparse``
objects under ``"cfg"``) becomes inert placeholders and is ignored; any other global (``os.system``, torch tensors, ...) is
refused. What comes from where (documented in ``docs/importers.md``):

- objects: ``data["objects"]`` (a list of dicts, the output of ConceptGraphs' ``MapObjectList.to_serializable``),
  object ``i`` gets id ``obj_<i>``; ``bg_objects`` (walls, floor, ceiling) are not imported;
- category: the most frequent entry of ``class_name`` (per-detection names; ties go to the earliest), else
  ``class_names[class_id]`` by the same rule, else ``"unknown"``;
- centre / size: the axis-aligned box around ``bbox_np`` (the 8 corners of ConceptGraphs' oriented box), else
  around ``pcd_np`` (the points); objects with neither are skipped. ``up_axis="y"`` maps (x, y, z) -> (x, -z, y);
- labels: fine/super category from the category and ``size_*`` from the size, with the project's rules
  (:func:`frame_retrieval.importers.plain_json.derive_labels`); materials unknown; never from captions;
- captions: ``--captions FILE`` (object index -> caption, see :func:`load_captions`), else the object's own
  ``consolidated_caption`` / ``caption`` key; short caption from ``refined_obj_tag`` / ``object_tag``;
- arrays: ``"visual"`` ``[n_objects, d]`` = ``clip_ft`` when every imported object has one of one length;
  ``"clip_text"`` ``[n_objects, d]`` = ``text_ft`` on the same condition; ``"text"`` = the text encoder on the
  captions (when any object has one).

Missing keys never stop an import; they are counted in the report (``missing``, ``skipped``, ``notes``).
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from frame_retrieval.importers import _restricted_pickle
from frame_retrieval.importers._common import detection_node
from frame_retrieval.importers.plain_json import _SCENE_ID_RE, ImportReport, read_json_file, write_import
from frame_retrieval.limits import InputLimits
from frame_retrieval.memory.model import ObjectNode, Scene

log = logging.getLogger(__name__)

SOURCE_NAME = "conceptgraphs"
UNKNOWN_CATEGORY = "unknown"
#: Caption keys, first present non-empty string wins (per object in the pickle or in a captions file entry).
CAPTION_KEYS: tuple[str, ...] = ("consolidated_caption", "caption", "summary", "captions")
#: Short-caption keys, likewise.
TAG_KEYS: tuple[str, ...] = ("refined_obj_tag", "object_tag", "tag")

UpAxis = Literal["z", "y"]


def _first_text(entry: Mapping[str, Any], keys: Sequence[str]) -> str:
    for k in keys:
        v = entry.get(k)
        if isinstance(v, list | tuple):
            v = next((x for x in v if isinstance(x, str) and x.strip()), None)
        if isinstance(v, str) and v.strip():
            return v.strip()
    return ""


def load_captions(path: str | Path, limits: InputLimits | None = None) -> dict[int, tuple[str, str]]:
    """Read a captions file: object index -> (caption, short caption).

    Accepted forms (JSON):

    - an object ``{"0": "a wooden chair", "3": {...}}``: key = object index, value = a caption string or an
      object with a caption key (:data:`CAPTION_KEYS`) and optionally a tag key (:data:`TAG_KEYS`);
    - a list of such objects, each with ``"id"`` (or ``"object_id"``/``"index"``) = the object index (the
      ConceptGraphs ``sg_cache`` caption files), or a list of strings in object order.

    Raises:
        ValueError: unreadable JSON (not UTF-8, too large or too deep: see :mod:`frame_retrieval.limits`) or an
            entry without an index (the message names it).
    """
    p = Path(path)
    doc = read_json_file(
        p, "captions file", limits, fix="pass a UTF-8 JSON file mapping object index -> caption (see docs/importers.md)"
    )
    items: list[tuple[Any, Any]]
    if isinstance(doc, dict):
        items = list(doc.items())
    elif isinstance(doc, list):
        items = []
        for n, entry in enumerate(doc):
            if isinstance(entry, str):
                items.append((n, entry))
                continue
            if not isinstance(entry, dict):
                raise ValueError(f"{p}: entry [{n}] is {type(entry).__name__}; use a caption string or an object.")
            key = next((entry[k] for k in ("id", "object_id", "index") if k in entry), None)
            if key is None:
                raise ValueError(
                    f"{p}: entry [{n}] has no 'id' (the object index). Fix: add \"id\": <index> to every entry, "
                    'or use the form {"<index>": "caption"}.'
                )
            items.append((key, entry))
    else:
        raise ValueError(f"{p} must hold a JSON object (index -> caption) or a list; got {type(doc).__name__}.")
    out: dict[int, tuple[str, str]] = {}
    for key, value in items:
        try:
            idx = int(str(key).removeprefix("obj_"))
        except ValueError:
            raise ValueError(
                f"{p}: key {key!r} is not an object index. Fix: use the object's position in the map's 'objects' "
                "list (0, 1, ...) or 'obj_<index>'."
            ) from None
        if isinstance(value, str):
            out[idx] = (value.strip(), "")
        elif isinstance(value, dict):
            out[idx] = (_first_text(value, CAPTION_KEYS), _first_text(value, TAG_KEYS))
        else:
            raise ValueError(f"{p}: the caption of object {idx} is {type(value).__name__}; use a string or an object.")
    return out


def majority_class(obj: Mapping[str, Any], class_names: Sequence[Any] | None) -> str | None:
    """The most frequent per-detection class name of a ConceptGraphs object (ties: the earliest), or None.

    Reads ``class_name`` (a list of names, or one string); without it, maps ``class_id`` (list of ints) through
    the map's top-level ``class_names``.
    """
    names: list[str] = []
    raw = obj.get("class_name")
    if isinstance(raw, str):
        names = [raw]
    elif isinstance(raw, list | tuple):
        names = [str(n).strip() for n in raw if isinstance(n, str) and n.strip()]
    if not names and class_names is not None and isinstance(obj.get("class_id"), list | tuple | np.ndarray):
        for cid in np.asarray(obj["class_id"]).ravel().tolist():
            if isinstance(cid, int) and 0 <= cid < len(class_names) and isinstance(class_names[cid], str):
                names.append(class_names[cid])
    names = [n.strip() for n in names if n.strip()]
    if not names:
        return None
    return Counter(names).most_common(1)[0][0]


def _points(value: Any, up_axis: UpAxis) -> np.ndarray | None:
    """``[n, 3]`` finite float64 points (z up) from a bbox/pcd entry, or None when unusable."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError, RecursionError):  # OverflowError: an int beyond float64
        return None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        return None
    arr = arr[np.isfinite(arr).all(axis=1)]
    if arr.shape[0] == 0:
        return None
    if up_axis == "y":
        arr = np.stack([arr[:, 0], -arr[:, 2], arr[:, 1]], axis=1)
    return arr


def box_from_points(points: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(centre, size) of the axis-aligned box around ``points`` ``[n, 3]`` (metres)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    c, s = (lo + hi) / 2.0, hi - lo
    return (float(c[0]), float(c[1]), float(c[2])), (float(s[0]), float(s[1]), float(s[2]))


def _vector(value: Any) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError, OverflowError, RecursionError):
        return None
    if arr.size == 0 or not np.isfinite(arr).all():
        return None
    return arr


def read_conceptgraphs(
    pkl: str | Path,
    scene_id: str,
    captions: Mapping[int, tuple[str, str]] | None = None,
    up_axis: UpAxis = "z",
    limits: InputLimits | None = None,
) -> tuple[Scene, ImportReport]:
    """Read one ConceptGraphs map into a :class:`Scene` (``"visual"``/``"clip_text"`` arrays where complete).

    Args:
        pkl: ``pcd_saves/full_pcd_*.pkl.gz`` (or an uncompressed ``.pkl``), read with the restricted unpickler.
        scene_id: the scene's id in the memory (letters, digits, ``_``, ``-``, ``.``).
        captions: object index -> (caption, short caption), e.g. from :func:`load_captions`; overrides the
            objects' own caption keys.
        up_axis: the map's vertical axis (``"z"``: stored as is; ``"y"``: (x, y, z) -> (x, -z, y)).
        limits: size limits for the pickle (default :meth:`InputLimits.from_env`; see :mod:`frame_retrieval.limits`).

    Returns:
        (the scene, a report with ``missing``/``skipped``/``notes`` filled; the rest is filled on writing).

    Raises:
        RestrictedUnpicklingError: the file references a forbidden global (named in the message), or asks for more
            than ``limits`` allow (:class:`~frame_retrieval.importers._restricted_pickle.PickleLimitError`).
        ValueError: a bad scene id or up axis, a pickle without an ``objects`` list, or one from which no object
            could be imported.
    """
    if not isinstance(scene_id, str) or not _SCENE_ID_RE.match(scene_id):
        raise ValueError(
            f"--scene-id {scene_id!r} is not a safe scene id; use letters, digits, '_', '-' and '.' only "
            "(not starting with '.' or '-'), e.g. replica_room0."
        )
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis must be 'z' or 'y'; got {up_axis!r}.")
    limits = limits or InputLimits.from_env()
    data, used = _restricted_pickle.load_with_placeholders(pkl, _restricted_pickle.CONCEPTGRAPHS_PLACEHOLDERS, limits)
    report = ImportReport(source=SOURCE_NAME)
    if used:
        report.notes.append(
            "ignored non-data objects (saved run config) read as inert placeholders: "
            + ", ".join(f"{k} x{v}" for k, v in sorted(used.items()))
        )
    raw_objects, class_names = _object_list(pkl, data, limits)
    captions = dict(captions or {})
    missing: Counter[str] = Counter()
    skipped: Counter[str] = Counter()
    nodes: list[ObjectNode] = []
    clip: list[np.ndarray | None] = []
    text_ft: list[np.ndarray | None] = []
    for i, obj in enumerate(raw_objects):
        read = _read_object(i, obj, scene_id, class_names, captions, up_axis, missing, skipped)
        if read is not None:
            nodes.append(read[0])
            clip.append(read[1])
            text_ft.append(read[2])
    if not nodes:
        why = ", ".join(f"{why}: {k}" for why, k in skipped.items()) or "the list is empty"
        raise ValueError(
            f"{pkl}: no object could be imported from the {len(raw_objects)} entries of 'objects' ({why}). Fix: "
            "each object needs to be a dict with 'bbox_np' (8 box corners) or 'pcd_np' (points), [n, 3] numbers."
        )
    unused = sorted(set(captions) - {int(n.extra["conceptgraphs_index"]) for n in nodes})
    if unused:
        report.notes.append(f"{len(unused)} caption(s) name no imported object (indices {unused[:10]}).")
    scene = Scene(
        scene_id,
        objects=nodes,
        meta={"source": SOURCE_NAME, "synthetic": False, "file": Path(pkl).name, "up_axis": up_axis},
    )
    _add_feature_arrays(scene, clip, text_ft, report)
    report.missing = dict(missing)
    report.skipped = dict(skipped)
    return scene, report


def _object_list(pkl: str | Path, data: Any, limits: InputLimits) -> tuple[list[Any], list[Any] | None]:
    """(``data["objects"]``, ``data["class_names"]`` when it is a list) of a loaded map; a bare list is the objects.

    Raises:
        ValueError: no ``objects`` list (the message says what the file holds), or more than ``max_elements``.
    """
    if isinstance(data, dict):
        raw_objects = data.get("objects")
        class_names = data.get("class_names") if isinstance(data.get("class_names"), list) else None
    else:
        raw_objects, class_names = data, None
    if not isinstance(raw_objects, list):
        if isinstance(data, dict) and "objects" in data:
            found = f"'objects' is a {type(raw_objects).__name__}, not a list"
        elif isinstance(data, dict):
            found = f"the dict has no 'objects' key (keys: {sorted(map(str, data))[:20]})"
        else:
            found = f"the file holds a {type(data).__name__}, not a dict"
        raise ValueError(
            f"{pkl}: no 'objects' list ({found}). Is this a ConceptGraphs pcd_saves/full_pcd_*.pkl.gz file? It needs a dict with "
            "'objects' = a list of object dicts (MapObjectList.to_serializable())."
        )
    if len(raw_objects) > limits.max_elements:
        raise limits.refuse("max_elements", f"{pkl}: 'objects' lists too many entries", len(raw_objects))
    return raw_objects, class_names


def _read_object(
    i: int,
    obj: Any,
    scene_id: str,
    class_names: Sequence[Any] | None,
    captions: Mapping[int, tuple[str, str]],
    up_axis: UpAxis,
    missing: Counter[str],
    skipped: Counter[str],
) -> tuple[ObjectNode, np.ndarray | None, np.ndarray | None] | None:
    """(node, ``clip_ft`` ``[d]`` or None, ``text_ft`` ``[d]`` or None) of object ``i``, or None when it is skipped.

    What it lacks is counted in ``missing``, why it is skipped in ``skipped``.
    """
    if not isinstance(obj, Mapping):
        skipped["not a dict"] += 1
        return None
    geometry = "bbox_np"
    pts = _points(obj["bbox_np"], up_axis) if "bbox_np" in obj else None
    if pts is None:
        missing["bbox_np"] += 1
        geometry = "pcd_np"
        pts = _points(obj["pcd_np"], up_axis) if "pcd_np" in obj else None
        if pts is None:
            missing["pcd_np"] += 1
            skipped["no usable bbox_np or pcd_np"] += 1
            return None
    center, size = box_from_points(pts)
    category = majority_class(obj, class_names)
    if category is None:
        missing["class_name"] += 1
        category = UNKNOWN_CATEGORY
    oid = f"obj_{i}"
    if i in captions:
        caption, short = captions[i]
    else:
        caption, short = _first_text(obj, CAPTION_KEYS), _first_text(obj, TAG_KEYS)
    vis = _vector(obj.get("clip_ft"))
    if vis is None:
        missing["clip_ft"] += 1
    tft = _vector(obj.get("text_ft"))
    if tft is None:
        missing["text_ft"] += 1
    extra: dict[str, Any] = {"conceptgraphs_index": i}
    for key in ("num_detections", "n_points"):
        v = obj.get(key)
        if isinstance(v, int | np.integer) and not isinstance(v, bool):
            extra[key] = int(v)
    extra["geometry"] = geometry
    return detection_node(scene_id, oid, category, center, size, caption, short, extra), vis, tft


def _add_feature_arrays(
    scene: Scene, clip: Sequence[np.ndarray | None], text_ft: Sequence[np.ndarray | None], report: ImportReport
) -> None:
    """Set ``"visual"`` / ``"clip_text"`` ``[n_objects, d]`` (float32) when every object has a vector of one length.

    Otherwise the report notes why the array is not written.
    """
    for name, vecs, key in (("visual", clip, "clip_ft"), ("clip_text", text_ft, "text_ft")):
        if not scene.objects:
            continue
        dims = {v.size for v in vecs if v is not None}
        if any(v is None for v in vecs) or len(dims) != 1:
            why = (
                f"{sum(v is None for v in vecs)} of {len(vecs)} objects lack a usable {key}"
                if any(v is None for v in vecs)
                else f"{key} lengths differ ({sorted(dims)})"
            )
            report.notes.append(f"no {name!r} array written: {why}.")
            continue
        scene.arrays[name] = np.stack([v for v in vecs if v is not None]).astype(np.float32)


def import_conceptgraphs(
    pkl: str | Path,
    scene_id: str,
    out: str | Path,
    captions_file: str | Path | None = None,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    up_axis: UpAxis = "z",
    progress: bool = False,
    limits: InputLimits | None = None,
) -> ImportReport:
    """Import one ConceptGraphs map as scene ``scene_id`` of a memory root at ``out``; returns the report.

    Args:
        pkl: the ``full_pcd_*.pkl.gz`` file.
        scene_id: the scene's id.
        out: memory root; must be empty/absent unless ``force`` (replace a memory root) or ``append`` (add the
            scene to an existing root; with ``force`` too, replace a scene of the same id).
        captions_file: optional JSON object index -> caption (see :func:`load_captions`).
        text_encoder: spec for the captions' ``"text"`` array (None = bundled MiniLM; ``"hashing:64"`` in tests).
        up_axis: the map's vertical axis.
        progress: progress bars (on a terminal).
        limits: size limits for the pickle and captions (default :meth:`InputLimits.from_env`).
    """
    limits = limits or InputLimits.from_env()
    caps = load_captions(captions_file, limits) if captions_file is not None else None
    scene, report = read_conceptgraphs(pkl, scene_id, caps, up_axis=up_axis, limits=limits)
    return write_import(
        [scene], out, report, SOURCE_NAME, text_encoder=text_encoder, force=force, append=append, progress=progress
    )


__all__ = [
    "SOURCE_NAME",
    "UNKNOWN_CATEGORY",
    "box_from_points",
    "import_conceptgraphs",
    "load_captions",
    "majority_class",
    "read_conceptgraphs",
]

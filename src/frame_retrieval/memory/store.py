"""The on-disk scene memory: one JSON + one safetensors file per scene, and an index for a memory root.

Layout of a memory root (documented field by field in ``docs/formats.md``, section "Scene memory")::

    ROOT/memory.json                   index: format, version, free meta, the scenes with their digests
    ROOT/scenes/<scene_id>.json        scene metadata: objects, edges, rooms, meta, array manifest
    ROOT/scenes/<scene_id>.safetensors the scene's arrays, each ``[n_objects, d]`` float32

Every file is written atomically (a temporary file in the same folder, flushed, then ``os.replace``); a scene's
arrays are written before its JSON, and the index last, so an interrupted save leaves either the old or the new
version readable, and a torn pair (new arrays, old JSON) is detected by the ``arrays_sha256`` the JSON carries.
Everything is validated on save and on load; problems raise :class:`MemoryFormatError` naming the file, the
object/field and the fix. No pickle anywhere.

Single writer: the store does no locking; run one process that writes a root at a time.
"""

from __future__ import annotations

import contextlib
import difflib
import hashlib
import json
import logging
import math
import os
import re
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval._io import atomic_write_bytes
from frame_retrieval._wording import fix
from frame_retrieval.limits import InputLimitError, check_json_depth, describe_unicode_error
from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.vocab import ATTRIBUTE_INDEX, check_attribute

logger = logging.getLogger(__name__)

SCENE_FORMAT = "frame-scene"
SCENE_VERSION = 1
MEMORY_FORMAT = "frame-memory"
MEMORY_VERSION = 1
INDEX_NAME = "memory.json"
SCENES_DIR = "scenes"
#: Arrays whose name starts with this hold derived probe scores (see ``docs/architecture.md``).
CACHE_PREFIX = "cache."
#: The scene meta key that describes cache columns; excluded from the content hash with the cache arrays.
CACHE_META_KEY = "caches"

SCENE_FIELDS: tuple[str, ...] = (
    "format",
    "version",
    "scene_id",
    "meta",
    "rooms",
    "objects",
    "edges",
    "arrays",
    "arrays_sha256",
)
OBJECT_FIELDS: tuple[str, ...] = (
    "object_id",
    "asset_id",
    "category",
    "labels",
    "center",
    "size",
    "room",
    "caption",
    "short_caption",
    "extra",
)
ROOM_FIELDS: tuple[str, ...] = ("room_id", "room_type")
EDGE_FIELDS: tuple[str, ...] = ("subject", "relation", "object")
MANIFEST_FIELDS: tuple[str, ...] = ("shape", "dtype")
INDEX_FIELDS: tuple[str, ...] = ("format", "version", "meta", "scenes")
INDEX_SCENE_FIELDS: tuple[str, ...] = ("scene_id", "n_objects", "sha256", "content_sha256")

_SCENE_ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")


class MemoryFormatError(ValueError):
    """A scene memory file (or a scene about to be saved) breaks the format; the message says where and how to fix."""


def _fail(source: str, where: str, what: str, fix: str) -> MemoryFormatError:
    loc = f"{source}: {where}" if where else source
    return MemoryFormatError(f"{loc}: {what}. Fix: {fix}")


def _fix_list_scenes(root: Path, prefix: str = "") -> str:
    return prefix + fix(
        f"list the scenes with MemoryStore({str(root)!r}).scene_ids()",
        f"list the scenes with `frame memory scenes --memory {root}`",
    )


def _fix_rebuild_index(root: Path) -> str:
    return fix(
        f"rebuild the index with MemoryStore.rebuild_index({str(root)!r})",
        f"rebuild the index with `frame memory reindex --memory {root}`",
    )


# ---------------------------------------------------------------------------------------------- atomic writes
# ---------------------------------------------------------------------------------------------- JSON helpers
def _jsonable(value: Any, source: str, where: str) -> Any:
    """A canonical JSON-ready copy of free-form metadata: dict keys sorted, tuples -> lists, numpy scalars -> Python."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k in sorted(value, key=lambda x: str(x)):
            if not isinstance(k, str):
                raise _fail(
                    source,
                    where,
                    f"has a non-string key {k!r} ({type(k).__name__})",
                    "use string keys in meta/extra dicts (JSON objects only have string keys)",
                )
            out[k] = _jsonable(value[k], source, f"{where}[{k!r}]")
        return out
    if isinstance(value, list | tuple):
        return [_jsonable(v, source, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise _fail(
            source,
            where,
            f"is {value!r}",
            "store only finite numbers in metadata (JSON has no NaN/inf); use null for missing values",
        )
    if value is None or isinstance(value, str | bool | int | float):
        return value
    raise _fail(
        source,
        where,
        f"is not JSON-serialisable ({type(value).__name__})",
        "store only str, int, float, bool, None, lists and dicts with string keys in meta/extra",
    )


def _reject_constant(name: str) -> Any:
    raise ValueError(f"JSON constant {name} (NaN/Infinity are not allowed)")


def _read_bytes(path: Path, what: str) -> bytes:
    """The bytes of a store file, or a :class:`MemoryFormatError` that says why it cannot be read."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise _fail(
            str(path),
            "",
            f"{what} not found",
            "check the path; a memory root holds memory.json and scenes/<scene_id>.json",
        ) from None
    except IsADirectoryError:
        raise _fail(
            str(path), "", f"the {what} is a folder, not a file", f"remove or rename that folder; {path.name} must be a file"
        ) from None
    except PermissionError:
        raise _fail(str(path), "", f"the {what} cannot be read (permission denied)", "make it readable (chmod u+r)") from None
    except OSError as e:
        raise _fail(str(path), "", f"the {what} cannot be read ({e.strerror or e})", "check the file and the disk") from None


def _read_json(path: Path, what: str, raw: bytes | None = None) -> Any:
    if raw is None:
        raw = _read_bytes(path, what)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _fail(
            str(path),
            "",
            f"is not UTF-8 text ({describe_unicode_error(e)})",
            "the file is corrupt or not a FRAME file; restore it, or re-create it with frame_retrieval.memory.store",
        ) from None
    try:
        check_json_depth(text, f"the {what}", cli=False)
    except InputLimitError as e:
        raise _fail(str(path), "", str(e).rstrip("."), "or, if the file is corrupt, restore or re-create it") from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise _fail(str(path), "", "is nested too deep to parse", "restore or re-create the file") from None
    except ValueError as e:
        raise _fail(
            str(path),
            "",
            f"is not valid JSON ({e})",
            fix(
                "the file is corrupt; re-create it with frame_retrieval.memory.store (save_scene / MemoryStore.save)",
                "the file is corrupt; restore it, or rebuild the memory with the command that made it "
                "(`frame world build`, `frame import ...`)",
            ),
        ) from None


def _dump(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False, separators=(", ", ": "))


def _render_scene_json(doc: dict[str, Any]) -> bytes:
    """Deterministic, diff-friendly rendering: top-level keys in order, one room/object/edge/array per line."""
    lines = ["{"]
    keys = list(doc)
    for n, key in enumerate(keys):
        value = doc[key]
        comma = "," if n < len(keys) - 1 else ""
        if isinstance(value, list) and value:
            lines.append(f" {_dump(key)}: [")
            lines.extend(f"  {_dump(v)}{',' if i < len(value) - 1 else ''}" for i, v in enumerate(value))
            lines.append(f" ]{comma}")
        elif key == "arrays" and value:
            lines.append(f" {_dump(key)}: {{")
            items = list(value.items())
            lines.extend(
                f"  {_dump(k)}: {_dump(v)}{',' if i < len(items) - 1 else ''}" for i, (k, v) in enumerate(items)
            )
            lines.append(f" }}{comma}")
        else:
            lines.append(f" {_dump(key)}: {_dump(value)}{comma}")
    lines.append("}")
    return ("\n".join(lines) + "\n").encode("utf-8")


# ---------------------------------------------------------------------------------------------- validation
def _check_fields(d: Any, fields: tuple[str, ...], source: str, where: str, kind: str) -> None:
    if not isinstance(d, dict):
        raise _fail(
            source,
            where,
            f"{kind} must be a JSON object, got {type(d).__name__}",
            f"write {kind} as an object with fields {list(fields)}",
        )
    missing = [f for f in fields if f not in d]
    if missing:
        raise _fail(
            source, where, f"missing field(s) {missing}", f"every {kind} needs exactly the fields {list(fields)}"
        )
    extra = [f for f in d if f not in fields]
    if extra:
        hints = []
        for f in extra:
            close = difflib.get_close_matches(str(f), fields, n=1)
            hints.append(f"{f!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise _fail(
            source,
            where,
            f"unknown field(s) {', '.join(hints)}",
            f"a {kind} has exactly the fields {list(fields)}; put free-form data in 'meta' (scenes) or 'extra' (objects)",
        )


def _check_str(v: Any, source: str, where: str, *, nonempty: bool = False) -> str:
    if not isinstance(v, str):
        raise _fail(source, where, f"must be a string, got {type(v).__name__} {v!r}", "write it as a JSON string")
    if nonempty and not v:
        raise _fail(source, where, "must be a non-empty string", "give it a value")
    return v


def _check_vec3(v: Any, source: str, where: str, *, nonneg: bool = False) -> tuple[float, float, float]:
    if (
        not isinstance(v, list)
        or len(v) != 3
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    ):
        raise _fail(
            source, where, f"must be a list of 3 numbers (x, y, z in metres, z up), got {v!r}", "write it as [x, y, z]"
        )
    if not all(_is_finite(x) for x in v):
        shown = [x if _is_finite(x) or not isinstance(x, int) else f"<{len(str(abs(x)))}-digit integer>" for x in v]
        raise _fail(
            source, where, f"has a non-finite or out-of-range value {shown}", "use finite numbers (bbox centre/size in metres)"
        )
    if nonneg and any(x < 0 for x in v):
        raise _fail(
            source,
            where,
            f"has a negative extent {v!r}",
            "bbox size is the (x, y, z) extent in metres and must be >= 0",
        )
    return (float(v[0]), float(v[1]), float(v[2]))


def _is_finite(x: float) -> bool:
    """False for NaN/inf and integers beyond the float range (``10**400``, which ``math.isfinite`` cannot take)."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _validate_scene_doc(doc: Any, source: str) -> None:
    """Validate a scene JSON document (as loaded, or as about to be written). Arrays are checked separately."""
    _check_fields(doc, SCENE_FIELDS, source, "", "scene file")
    if doc["format"] != SCENE_FORMAT:
        raise _fail(
            source,
            "format",
            f"is {doc['format']!r}, expected {SCENE_FORMAT!r}",
            "this is not a FRAME scene file; point at scenes/<scene_id>.json of a memory root",
        )
    if doc["version"] != SCENE_VERSION:
        raise _fail(
            source,
            "version",
            f"is {doc['version']!r}; this build reads version {SCENE_VERSION}",
            "upgrade frame-retrieval to read newer files, or re-save the scene with this version",
        )
    sid = _check_str(doc["scene_id"], source, "scene_id", nonempty=True)
    if not _SCENE_ID_RE.match(sid):
        raise _fail(
            source,
            "scene_id",
            f"{sid!r} is not a safe file name",
            "use letters, digits, '_', '-' and '.' only (not starting with '.' or '-')",
        )
    if not isinstance(doc["meta"], dict):
        raise _fail(
            source, "meta", f"must be a JSON object, got {type(doc['meta']).__name__}", "use {} for no metadata"
        )
    if not isinstance(doc["arrays_sha256"], str):
        raise _fail(source, "arrays_sha256", "must be a hex string", "re-save the scene")
    room_ids = _validate_rooms(doc, source)
    object_ids = _validate_objects(doc, source, room_ids)
    _validate_edges(doc, source, object_ids)
    _validate_manifest(doc, source)


def _validate_rooms(doc: Any, source: str) -> set[str]:
    """Check ``doc["rooms"]``; return the declared room ids."""
    if not isinstance(doc["rooms"], list):
        raise _fail(source, "rooms", f"must be a list, got {type(doc['rooms']).__name__}", "use [] for no rooms")
    room_ids: set[str] = set()
    for i, r in enumerate(doc["rooms"]):
        where = f"rooms[{i}]"
        _check_fields(r, ROOM_FIELDS, source, where, "room")
        rid = _check_str(r["room_id"], source, f"{where}.room_id", nonempty=True)
        _check_str(r["room_type"], source, f"{where}.room_type")
        if rid in room_ids:
            raise _fail(
                source, f"{where}.room_id", f"duplicate room id {rid!r}", "room ids must be unique within a scene"
            )
        room_ids.add(rid)
    return room_ids


def _validate_objects(doc: Any, source: str, room_ids: set[str]) -> set[str]:
    """Check ``doc["objects"]`` (fields, unique ids, labels, boxes, rooms); return the object ids."""
    if not isinstance(doc["objects"], list):
        raise _fail(source, "objects", f"must be a list, got {type(doc['objects']).__name__}", "use [] for no objects")
    object_ids: set[str] = set()
    for i, o in enumerate(doc["objects"]):
        where = f"objects[{i}]"
        _check_fields(o, OBJECT_FIELDS, source, where, "object")
        oid = _check_str(o["object_id"], source, f"{where}.object_id", nonempty=True)
        where = f"objects[{i}] (object_id {oid!r})"
        if oid in object_ids:
            raise _fail(
                source,
                f"{where}.object_id",
                f"duplicate object id {oid!r}",
                "object ids must be unique within a scene; rename or drop one of them",
            )
        object_ids.add(oid)
        _check_str(o["asset_id"], source, f"{where}.asset_id")
        _check_str(o["category"], source, f"{where}.category")
        _check_str(o["caption"], source, f"{where}.caption")
        _check_str(o["short_caption"], source, f"{where}.short_caption")
        if not isinstance(o["extra"], dict):
            raise _fail(
                source,
                f"{where}.extra",
                f"must be a JSON object, got {type(o['extra']).__name__}",
                "use {} for no extra metadata",
            )
        _validate_labels(o["labels"], source, where)
        _check_vec3(o["center"], source, f"{where}.center")
        _check_vec3(o["size"], source, f"{where}.size", nonneg=True)
        room = o["room"]
        if room is not None:
            _check_str(room, source, f"{where}.room")
            if room not in room_ids:
                have = sorted(room_ids)
                raise _fail(
                    source,
                    f"{where}.room",
                    f"refers to room {room!r}, which the scene does not declare (declared: {have or 'none'})",
                    "add the room to 'rooms' or set the object's room to null",
                )
    return object_ids


def _validate_labels(labels: Any, source: str, where: str) -> None:
    """Check an object's labels: vocabulary attribute -> true/false."""
    if not isinstance(labels, dict):
        raise _fail(
            source,
            f"{where}.labels",
            f"must be a JSON object attribute -> true/false, got {type(labels).__name__}",
            "use {} when no label is known",
        )
    for a, v in labels.items():
        if a not in ATTRIBUTE_INDEX:
            try:
                check_attribute(a)
            except ValueError as e:
                raise _fail(
                    source,
                    f"{where}.labels",
                    str(e).rstrip("."),
                    "use vocabulary attribute names (frame_retrieval.vocab.ATTRIBUTES) as label keys",
                ) from None
        if not isinstance(v, bool):
            raise _fail(
                source,
                f"{where}.labels[{a!r}]",
                f"must be true or false, got {v!r}",
                "write known labels as true/false and leave unknown attributes out",
            )


def _validate_edges(doc: Any, source: str, object_ids: set[str]) -> None:
    """Check ``doc["edges"]``: relation and two objects of the scene."""
    if not isinstance(doc["edges"], list):
        raise _fail(source, "edges", f"must be a list, got {type(doc['edges']).__name__}", "use [] for no edges")
    for i, edge in enumerate(doc["edges"]):
        where = f"edges[{i}]"
        _check_fields(edge, EDGE_FIELDS, source, where, "edge")
        _check_str(edge["relation"], source, f"{where}.relation", nonempty=True)
        for end in ("subject", "object"):
            oid = _check_str(edge[end], source, f"{where}.{end}", nonempty=True)
            if oid not in object_ids:
                raise _fail(
                    source,
                    f"{where}.{end}",
                    f"refers to unknown object id {oid!r}",
                    "edges may only connect objects of the same scene; drop the edge or add the object",
                )


def _validate_manifest(doc: Any, source: str) -> None:
    """Check ``doc["arrays"]``: safe names, 2-D float32 shapes with one row per object."""
    manifest = doc["arrays"]
    if not isinstance(manifest, dict):
        raise _fail(
            source,
            "arrays",
            f"must be a JSON object name -> {{shape, dtype}}, got {type(manifest).__name__}",
            "use {} for no arrays",
        )
    n = len(doc["objects"])
    for name, entry in manifest.items():
        where = f"arrays[{name!r}]"
        _check_array_name(name, source)
        _check_fields(entry, MANIFEST_FIELDS, source, where, "array manifest entry")
        shape = entry["shape"]
        if not isinstance(shape, list) or not all(
            isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in shape
        ):
            raise _fail(
                source, f"{where}.shape", f"must be a list of non-negative integers, got {shape!r}", "re-save the scene"
            )
        if len(shape) != 2:
            raise _fail(source, f"{where}.shape", f"is {shape}, not 2-D", "every array is [n_objects, d]")
        if shape[0] != n:
            raise _fail(
                source,
                f"{where}.shape",
                f"has {shape[0]} rows but the scene has {n} objects",
                "every array needs one row per object, in object order",
            )
        if entry["dtype"] != "float32":
            raise _fail(
                source, f"{where}.dtype", f"is {entry['dtype']!r}; only 'float32' is allowed", "store arrays as float32"
            )


def _check_array_name(name: Any, source: str) -> None:
    if not isinstance(name, str) or not name or name.startswith("__") or name != name.strip():
        raise _fail(
            source,
            f"arrays[{name!r}]",
            "is not a valid array name",
            "use a non-empty name without surrounding spaces, not starting with '__' (e.g. 'visual', 'text', 'cache.<hash>')",
        )


def _normalise_array(name: str, arr: Any, n_objects: int, source: str) -> np.ndarray:
    """Check one in-memory array for saving: ``[n_objects, d]``, floating, finite. Non-float32 floats are converted."""
    where = f"arrays[{name!r}]"
    if not isinstance(arr, np.ndarray):
        raise _fail(
            source,
            where,
            f"is a {type(arr).__name__}, not a numpy array",
            "store arrays as numpy float32 arrays [n_objects, d]",
        )
    if arr.dtype.kind != "f":
        raise _fail(
            source,
            where,
            f"has dtype {arr.dtype} (rejected: only floating arrays are accepted, stored as float32)",
            "convert it yourself if it is meant as numbers: arr.astype(np.float32)",
        )
    if arr.dtype != np.dtype(np.float32):
        logger.debug("%s: converting array %r from %s to float32", source, name, arr.dtype)
        with np.errstate(over="ignore"):
            arr = arr.astype(np.float32)
    if arr.ndim != 2:
        raise _fail(
            source,
            where,
            f"has shape {arr.shape}, not 2-D",
            "every array is [n_objects, d]; reshape a vector to [n_objects, 1]",
        )
    if arr.shape[0] != n_objects:
        raise _fail(
            source,
            where,
            f"has {arr.shape[0]} rows but the scene has {n_objects} objects",
            "every array needs one row per object, in object order (use Scene.add_objects/remove_objects to keep them aligned)",
        )
    _check_finite(arr, name, source)
    return np.ascontiguousarray(arr)


def _check_finite(arr: np.ndarray, name: str, source: str) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        rows = np.unique(np.nonzero(bad)[0])
        raise _fail(
            source,
            f"arrays[{name!r}]",
            f"has {int(bad.sum())} NaN/inf value(s) in row(s) {rows[:10].tolist()}{' ...' if len(rows) > 10 else ''} (float64 values beyond the float32 range become inf)",
            "recompute the embeddings of those objects, or remove the objects",
        )


# ---------------------------------------------------------------------------------------------- scene <-> doc
def _object_doc(o: ObjectNode, source: str, i: int) -> dict[str, Any]:
    def num(x: Any) -> Any:
        x = x.item() if isinstance(x, np.generic) else x
        return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else x

    def vec(v: Any) -> Any:
        if isinstance(v, tuple | list | np.ndarray):
            return [num(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
        return v

    labels: Any = o.labels
    if isinstance(labels, dict):
        known = sorted(labels, key=lambda a: (ATTRIBUTE_INDEX.get(a, len(ATTRIBUTE_INDEX)), str(a)))
        labels = {a: (bool(labels[a]) if isinstance(labels[a], np.bool_) else labels[a]) for a in known}
    where = f"objects[{i}] (object_id {o.object_id!r})"
    extra = _jsonable(o.extra, source, f"{where}.extra") if isinstance(o.extra, dict) else o.extra
    return {
        "object_id": o.object_id,
        "asset_id": o.asset_id,
        "category": o.category,
        "labels": labels,
        "center": vec(o.center),
        "size": vec(o.size),
        "room": o.room,
        "caption": o.caption,
        "short_caption": o.short_caption,
        "extra": extra,
    }


def _scene_doc(scene: Scene, arrays: Mapping[str, np.ndarray], arrays_sha256: str, source: str) -> dict[str, Any]:
    meta = _jsonable(scene.meta, source, "meta") if isinstance(scene.meta, dict) else scene.meta
    return {
        "format": SCENE_FORMAT,
        "version": SCENE_VERSION,
        "scene_id": scene.scene_id,
        "meta": meta,
        "rooms": [{"room_id": r.room_id, "room_type": r.room_type} for r in scene.rooms],
        "objects": [_object_doc(o, source, i) for i, o in enumerate(scene.objects)],
        "edges": [{"subject": e.subject, "relation": e.relation, "object": e.object} for e in scene.edges],
        "arrays": {name: {"shape": list(a.shape), "dtype": "float32"} for name, a in arrays.items()},
        "arrays_sha256": arrays_sha256,
    }


def _scene_from_doc(doc: dict[str, Any], arrays: dict[str, np.ndarray]) -> Scene:
    return Scene(
        scene_id=doc["scene_id"],
        objects=[
            ObjectNode(
                object_id=o["object_id"],
                asset_id=o["asset_id"],
                category=o["category"],
                labels=dict(o["labels"]),
                center=(float(o["center"][0]), float(o["center"][1]), float(o["center"][2])),
                size=(float(o["size"][0]), float(o["size"][1]), float(o["size"][2])),
                room=o["room"],
                caption=o["caption"],
                short_caption=o["short_caption"],
                extra=o["extra"],
            )
            for o in doc["objects"]
        ],
        arrays={name: arrays[name] for name in doc["arrays"]},
        edges=[Edge(e["subject"], e["relation"], e["object"]) for e in doc["edges"]],
        rooms=[Room(r["room_id"], r["room_type"]) for r in doc["rooms"]],
        meta=doc["meta"],
    )


def _encode_arrays(arrays: Mapping[str, np.ndarray]) -> bytes:
    """safetensors bytes of ``arrays`` (C-contiguous copies: safetensors would write a Fortran array's bytes as-is).

    The metadata holds a single key on purpose: safetensors writes metadata from a hash map, so the order of
    several keys (and hence the file bytes) would vary from run to run.
    """
    from safetensors.numpy import save

    return save({k: np.ascontiguousarray(v) for k, v in arrays.items()}, metadata={"format": SCENE_FORMAT + "-arrays"})


def _prepare(scene: Scene, source: str) -> tuple[dict[str, Any], bytes, bytes, dict[str, np.ndarray]]:
    """Validate ``scene`` for writing; returns (doc, json bytes, safetensors bytes, normalised arrays)."""
    if not isinstance(scene, Scene):
        raise _fail(source, "", f"expected a Scene, got {type(scene).__name__}", "build a frame_retrieval.memory.Scene")
    if not isinstance(scene.arrays, dict):
        raise _fail(
            source, "arrays", f"must be a dict name -> array, got {type(scene.arrays).__name__}", "use {} for no arrays"
        )
    arrays: dict[str, np.ndarray] = {}
    for name in sorted(scene.arrays, key=str):
        _check_array_name(name, source)
        arrays[name] = _normalise_array(name, scene.arrays[name], scene.n_objects, source)
    blob = _encode_arrays(arrays)
    doc = _scene_doc(scene, arrays, hashlib.sha256(blob).hexdigest(), source)
    _validate_scene_doc(doc, source)
    return doc, _render_scene_json(doc), blob, arrays


def scene_content_hash(scene: Scene, *, include_caches: bool = False) -> str:
    """Stable sha256 (hex) of a scene's content: metadata, objects, edges, rooms and arrays (bytes, shapes).

    With ``include_caches=False`` (the default) arrays named ``"cache.*"`` and ``meta["caches"]`` are left out: they
    are derived from probes, so adding or refreshing a score cache does not make a protocol built on the memory stale.
    The hash does not depend on dict insertion order or on whether the scene was loaded or built in memory.
    """
    source = f"scene {scene.scene_id!r}"
    arrays = {n: _normalise_array(n, scene.arrays[n], scene.n_objects, source) for n in sorted(scene.arrays, key=str)}
    return _content_hash(_scene_doc(scene, arrays, "", source), arrays, include_caches)


def _content_hash(doc: dict[str, Any], arrays: Mapping[str, np.ndarray], include_caches: bool) -> str:
    body = {k: v for k, v in doc.items() if k not in ("arrays", "arrays_sha256")}
    if not include_caches and isinstance(body["meta"], dict):
        body["meta"] = {k: v for k, v in body["meta"].items() if k != CACHE_META_KEY}
    h = hashlib.sha256()
    h.update(json.dumps(body, sort_keys=True, ensure_ascii=False, allow_nan=False).encode("utf-8"))
    for name in sorted(arrays):
        if not include_caches and name.startswith(CACHE_PREFIX):
            continue
        a = np.ascontiguousarray(arrays[name], dtype="<f4")
        h.update(f"\0{name}\0{list(a.shape)}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------- single scenes
def _scene_paths(path: str | os.PathLike[str], scene_id: str | None = None) -> tuple[Path, Path]:
    p = Path(path)
    if p.is_dir():
        if scene_id is None:
            raise _fail(
                str(p),
                "",
                "is a folder",
                "give the scene file (…/<scene_id>.json) or use MemoryStore(root).load(scene_id)",
            )
        p = p / scene_id
    elif p.suffix in (".json", ".safetensors"):
        p = p.with_suffix("")
    return p.parent / (p.name + ".json"), p.parent / (p.name + ".safetensors")


def save_scene(scene: Scene, path: str | os.PathLike[str]) -> Path:
    """Validate and write ``scene`` as ``<path>.json`` + ``<path>.safetensors`` (arrays first, both atomic).

    Args:
        scene: the scene; its arrays must be floating ``[n_objects, d]`` (float16/float64 are converted to float32,
            anything else is rejected).
        path: a file stem (``out/house_1``; a ``.json``/``.safetensors`` suffix is ignored) or an existing folder,
            in which case the files are ``<folder>/<scene_id>.json`` and ``.safetensors``.

    Returns:
        The path of the JSON file.

    Raises:
        MemoryFormatError: the scene breaks the format; nothing is written then.
    """
    json_path, st_path = _scene_paths(path, str(scene.scene_id) if isinstance(scene, Scene) else None)
    _, text, blob, _ = _prepare(scene, f"scene {getattr(scene, 'scene_id', '?')!r} (saving to {json_path})")
    atomic_write_bytes(st_path, blob)
    atomic_write_bytes(json_path, text)
    logger.debug("saved scene %s (%d objects) to %s", scene.scene_id, scene.n_objects, json_path)
    return json_path


def _load_with_doc(json_path: Path, st_path: Path) -> tuple[Scene, dict[str, Any], bytes]:
    from safetensors.numpy import load

    source = str(json_path)
    if not json_path.exists():
        raise _fail(
            source,
            "",
            "scene file not found",
            _fix_list_scenes(json_path.parent.parent, "check the path / scene id; "),
        )
    raw = _read_bytes(json_path, "scene file")
    doc = _read_json(json_path, "scene file", raw)
    _validate_scene_doc(doc, source)
    if not st_path.exists():
        raise _fail(
            str(st_path),
            "",
            f"arrays file missing (the scene's JSON {json_path.name} lists {sorted(doc['arrays'])})",
            "restore the file or re-save the scene",
        )
    blob = _read_bytes(st_path, "arrays file")
    if hashlib.sha256(blob).hexdigest() != doc["arrays_sha256"]:
        raise _fail(
            str(st_path),
            "",
            f"does not match arrays_sha256 in {json_path.name} (an interrupted save or a file edited or copied on its own)",
            "re-save the scene; the JSON and safetensors files of a scene are only valid as a pair",
        )
    try:
        arrays = load(blob)
    except Exception as e:
        raise _fail(str(st_path), "", f"is not a readable safetensors file ({e})", "re-save the scene") from None
    manifest = doc["arrays"]
    missing, extra = sorted(set(manifest) - set(arrays)), sorted(set(arrays) - set(manifest))
    if missing or extra:
        raise _fail(
            str(st_path),
            "",
            f"array names do not match the manifest in {json_path.name} (missing: {missing}, not in manifest: {extra})",
            "re-save the scene",
        )
    for name, arr in arrays.items():
        want = manifest[name]
        if arr.dtype != np.dtype(np.float32):
            raise _fail(
                str(st_path),
                f"arrays[{name!r}]",
                f"has dtype {arr.dtype} (rejected on load: files hold float32 only)",
                "re-save the scene from float32 arrays",
            )
        if list(arr.shape) != want["shape"]:
            raise _fail(
                str(st_path),
                f"arrays[{name!r}]",
                f"has shape {list(arr.shape)} but the manifest says {want['shape']}",
                "re-save the scene",
            )
        _check_finite(arr, name, str(st_path))
    return _scene_from_doc(doc, arrays), doc, raw


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Load and validate one scene from ``<stem>.json`` + ``<stem>.safetensors``.

    Args:
        path: the ``.json`` path, the ``.safetensors`` path or the stem without suffix.

    Returns:
        The :class:`Scene`; every array is ``[n_objects, d]`` float32, row i belongs to ``objects[i]``.

    Raises:
        MemoryFormatError: a file is missing, corrupt or breaks the format (the message names file, field and fix).
    """
    json_path, st_path = _scene_paths(path)
    return _load_with_doc(json_path, st_path)[0]


# ---------------------------------------------------------------------------------------------- the store
class MemoryStore:
    """A memory root: an index (``memory.json``) and one JSON + safetensors pair per scene under ``scenes/``.

    ``MemoryStore(root)`` (same as :meth:`open`) opens an existing root; :meth:`create` makes a new one.
    Scenes keep the order in which they were first saved.
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self._index_path = self.root / INDEX_NAME
        if self.root.exists() and not self.root.is_dir():
            raise _fail(
                str(self.root),
                "",
                "is a file, not a memory root (a memory root is a folder holding memory.json and scenes/)",
                "point at the folder made by `frame world build` or `frame import ...`, not at a file in it",
            )
        if not self.root.exists():
            raise _fail(
                str(self.root),
                "",
                "no memory index here: the folder does not exist",
                "check the path; build a memory with `frame world build --out DIR` or `frame import ... --out DIR`",
            )
        if not self._index_path.exists():
            raise _fail(
                str(self._index_path),
                "",
                "no memory index here",
                fix(
                    f"create the store with MemoryStore.create({str(self.root)!r}, meta) or point at an existing "
                    "memory root",
                    "point --memory at an existing memory root (a folder made by `frame world build --out DIR` or "
                    "`frame import ... --out DIR`)",
                ),
            )
        doc = _read_json(self._index_path, "memory index")
        self._validate_index(doc)
        self._meta: dict[str, Any] = doc["meta"]
        self._scenes: dict[str, dict[str, Any]] = {s["scene_id"]: s for s in doc["scenes"]}

    # construction ---------------------------------------------------------------------------------------------
    @classmethod
    def open(cls, root: str | os.PathLike[str]) -> MemoryStore:
        """Open an existing memory root."""
        return cls(root)

    @classmethod
    def create(cls, root: str | os.PathLike[str], meta: Mapping[str, Any] | None = None) -> MemoryStore:
        """Create an empty memory root (the folder may exist and hold other files, but no ``memory.json``).

        Args:
            root: the folder.
            meta: free JSON-serialisable metadata (world name, seed, ``synthetic`` flag, source, ...).
        """
        root = Path(root)
        index = root / INDEX_NAME
        if index.exists():
            raise _fail(
                str(index),
                "",
                "a memory store already exists here",
                fix(
                    "open it with MemoryStore.open(root), or choose an empty folder",
                    "choose an empty --out folder, or pass --force to replace it (--append to add to it) where the "
                    "command has those options",
                ),
            )
        meta_doc = _jsonable(dict(meta or {}), str(index), "meta")
        (root / SCENES_DIR).mkdir(parents=True, exist_ok=True)
        cls._write_index_doc(index, meta_doc, [])
        return cls(root)

    # index ----------------------------------------------------------------------------------------------------
    def _validate_index(self, doc: Any) -> None:
        src = str(self._index_path)
        _check_fields(doc, INDEX_FIELDS, src, "", "memory index")
        if doc["format"] != MEMORY_FORMAT:
            raise _fail(
                src, "format", f"is {doc['format']!r}, expected {MEMORY_FORMAT!r}", "point at a FRAME memory root"
            )
        if doc["version"] != MEMORY_VERSION:
            raise _fail(
                src,
                "version",
                f"is {doc['version']!r}; this build reads version {MEMORY_VERSION}",
                "upgrade frame-retrieval or rebuild the memory",
            )
        if not isinstance(doc["meta"], dict):
            raise _fail(src, "meta", "must be a JSON object", "use {} for no metadata")
        if not isinstance(doc["scenes"], list):
            raise _fail(src, "scenes", "must be a list", "use [] for no scenes")
        seen: set[str] = set()
        for i, s in enumerate(doc["scenes"]):
            _check_fields(s, INDEX_SCENE_FIELDS, src, f"scenes[{i}]", "index entry")
            sid = _check_str(s["scene_id"], src, f"scenes[{i}].scene_id", nonempty=True)
            n = s["n_objects"]
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise _fail(
                    src, f"scenes[{i}].n_objects", f"must be a non-negative integer, got {n!r}",
                    _fix_rebuild_index(self.root),
                )
            for key in ("sha256", "content_sha256"):
                if not isinstance(s[key], str) or not re.fullmatch(r"[0-9a-f]{64}", s[key]):
                    raise _fail(
                        src, f"scenes[{i}].{key}", f"must be a sha256 hex string, got {s[key]!r}",
                        _fix_rebuild_index(self.root),
                    )
            if sid in seen:
                raise _fail(
                    src,
                    f"scenes[{i}].scene_id",
                    f"duplicate scene id {sid!r}",
                    _fix_rebuild_index(self.root),
                )
            seen.add(sid)

    @staticmethod
    def _write_index_doc(path: Path, meta: dict[str, Any], scenes: list[dict[str, Any]]) -> None:
        doc = {"format": MEMORY_FORMAT, "version": MEMORY_VERSION, "meta": meta, "scenes": scenes}
        atomic_write_bytes(path, _render_scene_json(doc))

    def _write_index(self) -> None:
        self._write_index_doc(self._index_path, self._meta, list(self._scenes.values()))

    def _paths(self, scene_id: str) -> tuple[Path, Path]:
        d = self.root / SCENES_DIR
        return d / f"{scene_id}.json", d / f"{scene_id}.safetensors"

    def _require(self, scene_id: str) -> None:
        if scene_id not in self._scenes:
            close = difflib.get_close_matches(str(scene_id), list(self._scenes), n=3)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise KeyError(
                f"Memory {str(self.root)!r} has no scene {scene_id!r}.{hint} It has {len(self._scenes)} scene(s); "
                + fix("see MemoryStore.scene_ids().", f"list them with `frame memory scenes --memory {self.root}`.")
            )

    # reading --------------------------------------------------------------------------------------------------
    @property
    def meta(self) -> dict[str, Any]:
        """The root's free metadata (a copy; change it with :meth:`set_meta`)."""
        return json.loads(json.dumps(self._meta))

    def scene_ids(self) -> list[str]:
        """Scene ids in index order."""
        return list(self._scenes)

    def n_objects(self, scene_id: str) -> int:
        """Object count of a scene, from the index (no file read)."""
        self._require(scene_id)
        return int(self._scenes[scene_id]["n_objects"])

    def __len__(self) -> int:
        return len(self._scenes)

    def __contains__(self, scene_id: object) -> bool:
        return scene_id in self._scenes

    def load(self, scene_id: str) -> Scene:
        """Load and validate one scene.

        Raises:
            KeyError: no such scene (close ids are suggested).
            MemoryFormatError: the files are broken, or do not match the index (interrupted save, outside edit).
        """
        self._require(scene_id)
        json_path, st_path = self._paths(scene_id)
        scene, _, raw = _load_with_doc(json_path, st_path)
        if scene.scene_id != scene_id:
            raise _fail(
                str(json_path),
                "scene_id",
                f"is {scene.scene_id!r} but the file is indexed as {scene_id!r}",
                fix(
                    "a scene file must be named <scene_id>.json; re-save the scene through MemoryStore.save",
                    "a scene file must be named <scene_id>.json; rename it, then run "
                    f"`frame memory reindex --memory {self.root}`",
                ),
            )
        if hashlib.sha256(raw).hexdigest() != self._scenes[scene_id]["sha256"]:
            raise _fail(
                str(json_path),
                "",
                f"differs from the version recorded in {INDEX_NAME} (an interrupted save or an edit outside MemoryStore)",
                fix(
                    "re-save the scene with MemoryStore.save, or accept the files as they are with MemoryStore.reindex()",
                    "rebuild the memory with the command that made it, or accept the files as they are with "
                    f"`frame memory reindex --memory {self.root}`",
                ),
            )
        return scene

    def iter_scenes(self, progress: bool = False) -> Iterator[Scene]:
        """Yield every scene in index order (validated); progress on stderr when ``progress`` (``frame_retrieval._progress``)."""
        from frame_retrieval._progress import progress_iter

        for sid in progress_iter(self.scene_ids(), "reading scenes", "scene", enabled=progress):
            yield self.load(sid)

    def __iter__(self) -> Iterator[Scene]:
        return self.iter_scenes()

    def content_hash(self, *, include_caches: bool = False) -> str:
        """Stable sha256 (hex) of the memory content: the root meta and every scene's content hash, by sorted id.

        Independent of scene order and file formatting; with ``include_caches=False`` (default) ``"cache.*"`` arrays
        and ``meta["caches"]`` are left out (see :func:`scene_content_hash`). Computed from the digests recorded in
        the index at save time, so it reads no scene file; :meth:`load` refuses files that no longer match the index.
        """
        if include_caches:
            per = {sid: s["sha256"] for sid, s in self._scenes.items()}
        else:
            per = {sid: s["content_sha256"] for sid, s in self._scenes.items()}
        body = {"format": MEMORY_FORMAT, "version": MEMORY_VERSION, "meta": self._meta, "scenes": sorted(per.items())}
        return hashlib.sha256(json.dumps(body, sort_keys=True, ensure_ascii=False).encode("utf-8")).hexdigest()

    # writing --------------------------------------------------------------------------------------------------
    def _write_scene(self, scene: Scene) -> dict[str, Any]:
        sid = str(scene.scene_id) if isinstance(scene, Scene) else "?"
        json_path, st_path = self._paths(sid)
        doc, text, blob, arrays = _prepare(scene, f"scene {sid!r} (saving to {json_path})")
        atomic_write_bytes(st_path, blob)
        atomic_write_bytes(json_path, text)
        return {
            "scene_id": sid,
            "n_objects": scene.n_objects,
            "sha256": hashlib.sha256(text).hexdigest(),
            "content_sha256": _content_hash(doc, arrays, include_caches=False),
        }

    def save(self, scene: Scene) -> None:
        """Add or replace a scene: validate, write its arrays and JSON, then the index (each step atomic).

        Raises:
            MemoryFormatError: the scene breaks the format; nothing is written and the stored version is untouched.
        """
        self.save_many([scene])

    def save_many(self, scenes: Iterable[Scene], progress: bool = False) -> None:
        """Save several scenes and write the index once at the end (faster for bulk ingestion).

        A scene that fails validation raises before any of its files are written; the scenes saved before it stay
        saved and are indexed (the index is written on the way out, also on error).
        """
        from frame_retrieval._progress import progress_iter

        items: Iterable[Scene] = progress_iter(scenes, "saving scenes", "scene", enabled=progress)
        written = 0
        try:
            for scene in items:
                entry = self._write_scene(scene)
                self._scenes[entry["scene_id"]] = entry
                written += 1
        finally:
            if written:
                self._write_index()

    def remove(self, scene_id: str) -> None:
        """Remove a scene: the index is updated first (atomically), then its files are deleted."""
        self._require(scene_id)
        del self._scenes[scene_id]
        self._write_index()
        for p in self._paths(scene_id):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()

    def set_meta(self, meta: Mapping[str, Any]) -> None:
        """Replace the root's free metadata (written atomically)."""
        self._meta = _jsonable(dict(meta), str(self._index_path), "meta")
        self._write_index()

    def reindex(self, progress: bool = False) -> list[str]:
        """Rebuild the index from the scene files under ``scenes/`` (each is validated); returns the scene ids.

        Scenes already in the index keep their order; new files follow in sorted order. Use after an interrupted
        save or after copying scene files in by hand.
        """
        d = self.root / SCENES_DIR
        on_disk = sorted(p.name[: -len(".json")] for p in d.glob("*.json") if not p.name.startswith("."))
        order = [s for s in self._scenes if s in on_disk] + [s for s in on_disk if s not in self._scenes]
        from frame_retrieval._progress import progress_iter

        ids: Iterable[str] = progress_iter(order, "reindexing", "scene", enabled=progress)
        entries: dict[str, dict[str, Any]] = {}
        for sid in ids:
            json_path, st_path = self._paths(sid)
            scene, doc, raw = _load_with_doc(json_path, st_path)
            if scene.scene_id != sid:
                raise _fail(
                    str(json_path),
                    "scene_id",
                    f"is {scene.scene_id!r} but the file is named {sid}.json",
                    "rename the file to <scene_id>.json",
                )
            entries[sid] = {
                "scene_id": sid,
                "n_objects": scene.n_objects,
                "sha256": hashlib.sha256(raw).hexdigest(),
                "content_sha256": _content_hash(doc, scene.arrays, include_caches=False),
            }
        self._scenes = entries
        self._write_index()
        return list(entries)

    @classmethod
    def rebuild_index(cls, root: str | os.PathLike[str], progress: bool = False) -> MemoryStore:
        """Rewrite ``memory.json`` from the scene files under ``scenes/``, also when the index itself is damaged
        (unreadable, wrongly typed entries, duplicate ids); returns the store.

        The root's ``meta`` and the scene order are kept from the old index where it can still be read; scene files
        it does not list follow in sorted order. Every scene file is validated (:meth:`reindex`).
        """
        root = Path(root)
        index = root / INDEX_NAME
        if not (root / SCENES_DIR).is_dir():
            raise _fail(
                str(root),
                "",
                f"has no {SCENES_DIR}/ folder, so there is nothing to index",
                "point at a memory root (the folder made by `frame world build` or `frame import ...`)",
            )
        meta: dict[str, Any] = {}
        order: list[str] = []
        with contextlib.suppress(ValueError, OSError, RecursionError):
            doc = _read_json(index, "memory index")
            if isinstance(doc, dict) and isinstance(doc.get("meta"), dict):
                meta = _jsonable(doc["meta"], str(index), "meta")
            if isinstance(doc, dict) and isinstance(doc.get("scenes"), list):
                order = [s["scene_id"] for s in doc["scenes"] if isinstance(s, dict) and isinstance(s.get("scene_id"), str)]
        store = cls.__new__(cls)
        store.root = root
        store._index_path = index
        store._meta = meta
        store._scenes = {sid: {} for sid in dict.fromkeys(order)}
        store.reindex(progress=progress)
        return store

    def close(self) -> None:
        """Nothing to release (files are opened per call); here so a folder and a :class:`DbStore` close alike."""

    def __enter__(self) -> MemoryStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"MemoryStore({str(self.root)!r}, {len(self)} scenes)"


__all__ = [
    "CACHE_PREFIX",
    "MEMORY_FORMAT",
    "MEMORY_VERSION",
    "SCENE_FORMAT",
    "SCENE_VERSION",
    "MemoryFormatError",
    "MemoryStore",
    "load_scene",
    "save_scene",
    "scene_content_hash",
]

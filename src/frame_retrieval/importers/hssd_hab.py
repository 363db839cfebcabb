"""Import HSSD-hab scenes (the Habitat release of HSSD, the paper's source) as scene memories (``frame import hssd-hab``).

A dataset folder (the ``hssd-hab`` download, or any folder laid out like it) holds:

- ``scenes/<scene>.scene_instance.json``: ``object_instances``, each with a ``template_name`` (the asset hash), a
  ``translation`` [x, y, z], a ``rotation`` [w, x, y, z] and optionally ``non_uniform_scale`` / ``uniform_scale``
  (Habitat's frame: y up, metres);
- ``objects/**/<template>.object_config.json``: ``render_asset`` (the ``.glb``, relative to the config), and
  optionally ``up`` / ``front`` (the asset's axes; default [0, 1, 0] / [0, 0, -1]) and ``scale``;
- the ``.glb`` assets: bounds (the asset's size) and material names with PBR factors (:mod:`.glb`);
- ``semantics/objects.csv``: one row per asset with an id column (``id``) and ``main_category``,
  ``super_category``, ``isArticulatable`` (``--semantics`` to give another file);
- optionally ``semantics/scenes/<scene>.semantic_config.json``: ``region_annotations`` (rooms as floor polygons).

What comes from where (documented in ``docs/importers.md``):

- object id ``<template>@<index in object_instances>`` (as in hssd-mini), asset id = the template name;
- centre / size: the 8 corners of the GLB's bounds, through the config's axes and scales and the instance's
  rotation, scale and translation, as an axis-aligned box, stored z up: Habitat (x, y, z) -> (x, -z, y);
- labels (:func:`frame_retrieval.attributes.label_asset`): ``main_category`` -> fine category, ``super_category`` ->
  super category, ``isArticulatable`` -> ``articulatable``, the asset's own (upright, scaled) extent -> ``size_*``,
  the GLB's material names -> ``mat_*`` and its untextured PBR factors -> roughness / ``metallic``; an asset
  without a semantics row keeps its category labels unknown. Never from captions;
- caption: ``--captions`` (asset key -> sentence, e.g. hssd-mini's ``asset_captions.json``; a ``<hash>_part_<N>``
  key falls back to ``<hash>``); short caption: its first clause;
- rooms: the region whose floor polygon holds the object's centre (room type = the region's label);
- edges: none (scene instances hold no relations).
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval import attributes as attr_rules
from frame_retrieval.importers._common import is_number, shown_number
from frame_retrieval.importers.glb import GlbError, GlbInfo, box_corners, read_glb
from frame_retrieval.importers.plain_json import (
    _SCENE_ID_RE,
    ImportReport,
    InputFileError,
    SceneGraphFormatError,
    _is_finite,
    read_json_file,
    read_text_file,
    write_import,
)
from frame_retrieval.limits import InputLimits
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.vocab import FAMILY_OF

log = logging.getLogger(__name__)

SOURCE_NAME = "hssd-hab"
UNKNOWN_CATEGORY = "unknown"
SCENE_SUFFIX = ".scene_instance.json"
CONFIG_SUFFIX = ".object_config.json"
SEMANTIC_SUFFIX = ".semantic_config.json"
#: Columns of the semantics CSV that may hold the asset id (first present wins).
ID_COLUMNS: tuple[str, ...] = ("id", "template_name", "template", "hash", "asset_id", "object_id")
DEFAULT_UP = (0.0, 1.0, 0.0)
DEFAULT_FRONT = (0.0, 0.0, -1.0)
_TRUE = {"true", "1", "yes", "y", "t"}
_FALSE = {"false", "0", "no", "n", "f"}


# ---------------------------------------------------------------------------------------------- files
def load_semantics(path: str | Path, limits: InputLimits | None = None) -> dict[str, dict[str, Any]]:
    """The semantics CSV: asset id -> ``{"main_category", "super_category", "articulatable", "name"}``.

    ``articulatable`` is True/False from ``isArticulatable`` (true/false, 1/0, yes/no), None when blank or absent.

    Raises:
        ValueError: no id column or no ``main_category`` column (the header is named), a file that is not UTF-8 text.
    """
    p = Path(path)
    text = read_text_file(p, "semantics CSV", limits)
    reader = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in (reader.fieldnames or [])]
    lower = {h.lower(): h for h in header}
    id_col = next((lower[c] for c in ID_COLUMNS if c in lower), None)
    if id_col is None or "main_category" not in lower:
        raise ValueError(
            f"{p}: the semantics CSV needs an asset id column ({' or '.join(ID_COLUMNS)}) and 'main_category'; its "
            f"header is {header[:20]}. Fix: pass HSSD's semantics/objects.csv, or a CSV with columns "
            "id,main_category[,super_category,isArticulatable]."
        )
    sup, art, name = lower.get("super_category"), lower.get("isarticulatable"), lower.get("name")
    out: dict[str, dict[str, Any]] = {}
    for row in reader:
        row = {str(k).strip() if k is not None else "": v for k, v in row.items()}
        key = (row.get(id_col) or "").strip()
        if not key:
            continue
        a = (row.get(art) or "").strip().lower() if art else ""
        out[key] = {
            "main_category": (row.get(lower["main_category"]) or "").strip(),
            "super_category": (row.get(sup) or "").strip() if sup else "",
            "articulatable": True if a in _TRUE else False if a in _FALSE else None,
            "name": (row.get(name) or "").strip() if name else "",
        }
    return out


def _template_key(name: str) -> str:
    """``objects/3/3abc`` or ``3abc.object_config.json`` -> ``3abc``."""
    base = name.replace("\\", "/").rsplit("/", 1)[-1]
    for suffix in (CONFIG_SUFFIX, ".glb"):
        if base.endswith(suffix):
            base = base[: -len(suffix)]
    return base


def index_object_configs(dataset: Path) -> dict[str, Path]:
    """template name -> its ``*.object_config.json`` under ``dataset/objects`` (or the whole dataset folder)."""
    root = dataset / "objects" if (dataset / "objects").is_dir() else dataset
    out: dict[str, Path] = {}
    for cfg in sorted(root.rglob(f"*{CONFIG_SUFFIX}")):
        out.setdefault(_template_key(cfg.name), cfg)
    return out


def _vec(v: Any, n: int) -> tuple[float, ...] | None:
    if isinstance(v, list) and len(v) == n and all(is_number(x) for x in v):
        try:
            out = tuple(float(x) for x in v)
        except OverflowError:
            return None
        if all(math.isfinite(x) for x in out):
            return out
    return None


def _quat_wxyz(q: Sequence[float]) -> np.ndarray:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0:
        raise ValueError("zero quaternion")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def frame_change(up: Sequence[float], front: Sequence[float]) -> np.ndarray:
    """Rotation ``[3, 3]`` taking an asset whose axes are ``up`` / ``front`` to Habitat's (y up, -z front)."""
    u, f = np.asarray(up, float), np.asarray(front, float)
    if np.linalg.norm(u) == 0 or np.linalg.norm(f) == 0:
        raise ValueError("up and front must be non-zero")
    u, f = u / np.linalg.norm(u), f / np.linalg.norm(f)
    if abs(float(u @ f)) > 1e-3:
        raise ValueError(f"up {list(up)} and front {list(front)} are not perpendicular")
    asset = np.stack([np.cross(f, u), u, f], axis=1)
    default = np.stack([np.cross(DEFAULT_FRONT, DEFAULT_UP), DEFAULT_UP, DEFAULT_FRONT], axis=1)
    return default @ asset.T


class _Asset:
    """One template's resolved geometry and materials (cached per import)."""

    def __init__(self, local_lo: np.ndarray, local_hi: np.ndarray, info: GlbInfo, glb: Path) -> None:
        self.lo, self.hi, self.info, self.glb = local_lo, local_hi, info, glb


def _load_asset(template: str, configs: Mapping[str, Path], limits: InputLimits) -> _Asset | str:
    """The asset of ``template`` in Habitat's frame (config axes and scale applied), or why it cannot be read."""
    cfg_path = configs.get(template)
    if cfg_path is None:
        return f"no {template}{CONFIG_SUFFIX} under objects/"
    try:
        cfg = read_json_file(cfg_path, "object config", limits, fix="restore the object config from the dataset")
    except (InputFileError, OSError) as exc:
        return str(exc)
    if not isinstance(cfg, dict):
        return f"{cfg_path}: the object config is not a JSON object"
    render = cfg.get("render_asset")
    glb = cfg_path.parent / render if isinstance(render, str) and render else cfg_path.parent / f"{template}.glb"
    if not glb.is_file():
        return f"{cfg_path.name}: its render asset {glb.name} is missing ({glb})"
    try:
        info = read_glb(glb, limits)
    except (GlbError, OSError) as exc:
        return str(exc)
    up = _vec(cfg.get("up"), 3) or DEFAULT_UP
    front = _vec(cfg.get("front"), 3) or DEFAULT_FRONT
    scale = _vec(cfg.get("scale"), 3) or (1.0, 1.0, 1.0)
    if min(scale) <= 0:
        return f"{cfg_path.name}: 'scale' must be three positive numbers, got {list(scale)}. Fix: correct the object config"
    try:
        rot = frame_change(up, front)
    except ValueError as exc:
        return f"{cfg_path.name}: {exc}"
    corners = box_corners(info.bounds_min, info.bounds_max) @ rot.T * np.asarray(scale)
    return _Asset(corners.min(axis=0), corners.max(axis=0), info, glb)


def _regions(path: Path, limits: InputLimits, problems: list[str]) -> list[tuple[Room, np.ndarray, float, float]]:
    """(room, floor polygon ``[n, 2]`` (x, z), floor, top) of each usable region; malformed fields go to ``problems``."""
    doc = read_json_file(path, "semantic config", limits, fix="restore the scene's semantic config, or delete it")
    out: list[tuple[Room, np.ndarray, float, float]] = []
    regions = doc.get("region_annotations") if isinstance(doc, dict) else None
    if regions and not isinstance(regions, list):
        problems.append(
            f"{path.name}: 'region_annotations' must be a list of regions (each with a 'poly_loop'), got "
            f"{type(regions).__name__}. Fix: restore the scene's semantic config, or delete it"
        )
        return out
    for i, r in enumerate(regions or []):
        if not isinstance(r, dict):
            continue
        loop = r.get("poly_loop")
        pts = [_vec(v, 3) for v in loop] if isinstance(loop, list) else []
        if len(pts) < 3 or any(v is None for v in pts):
            continue
        poly = np.array([[v[0], v[2]] for v in pts if v is not None])
        where = f"{path.name}: region_annotations[{i}]"
        floor = _height(r, "floor_height", -math.inf, where, problems)
        height = _height(r, "extrusion_height", math.inf, where, problems)
        label = str(r.get("label") or r.get("name") or "unknown")
        top = floor + height if math.isfinite(floor) else math.inf  # no floor given: no vertical bound (-inf + inf)
        out.append((Room(f"region_{i}", label), poly, floor, top))
    return out


def _height(region: dict[str, Any], key: str, default: float, where: str, problems: list[str]) -> float:
    """``region[key]`` in metres; ``default`` when it is not a number, or (a problem) non-finite or out of range."""
    v: Any = region.get(key)
    if not is_number(v):
        return default
    if not _is_finite(v):
        problems.append(
            f"{where}.{key} is non-finite or out of range ({shown_number(v)}). "
            f"Fix: give the region's {key} in metres as a finite number, or leave it out"
        )
        return default
    return float(v)


def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    """Even-odd rule: is (x, y) inside the polygon ``[n, 2]``?"""
    inside = False
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < (x2 - x1) * (y - y1) / (y2 - y1) + x1:
            inside = not inside
    return inside


# ---------------------------------------------------------------------------------------------- reading
def list_scenes(dataset: str | Path) -> list[str]:
    """Scene ids of a dataset folder: the ``scenes/*.scene_instance.json`` names (sorted)."""
    d = Path(dataset) / "scenes"
    return sorted(p.name[: -len(SCENE_SUFFIX)] for p in d.glob(f"*{SCENE_SUFFIX}")) if d.is_dir() else []


def read_hssd_hab(
    dataset: str | Path,
    scene_ids: Sequence[str] | None = None,
    semantics: str | Path | None = None,
    captions: Mapping[str, str] | None = None,
    skip_broken: bool = False,
    limits: InputLimits | None = None,
) -> tuple[list[Scene], ImportReport]:
    """Read HSSD-hab scenes into :class:`Scene` s (no arrays yet; see the module docstring for the mapping).

    Args:
        dataset: the dataset folder (``scenes/``, ``objects/``, ``semantics/``).
        scene_ids: scenes to read (default: every ``scenes/*.scene_instance.json``).
        semantics: the semantics CSV (default: ``dataset/semantics/objects.csv`` when present).
        captions: asset key -> caption (e.g. :func:`frame_retrieval.importers.hssd_mini.load_captions`).
        skip_broken: skip (and count) objects whose config or GLB cannot be read, instead of refusing the import.
        limits: input size limits (default :meth:`InputLimits.from_env`).

    Raises:
        SceneGraphFormatError: every problem found (place, what, fix); nothing is returned then.
        ValueError / FileNotFoundError: no dataset folder, no scenes, an unknown scene id, an unreadable CSV.
    """
    root = Path(dataset)
    limits = limits or InputLimits.from_env()
    wanted = _wanted_scenes(root, scene_ids)
    report = ImportReport(source=SOURCE_NAME)
    sem = _semantics(root, semantics, limits, report)
    run = _Import(root, index_object_configs(root), sem, dict(captions or {}), skip_broken, limits)
    scenes = [scene for scene in (_read_scene(run, sid) for sid in wanted) if scene is not None]
    if run.problems:
        raise SceneGraphFormatError(str(root), run.problems)
    if not scenes:
        raise SceneGraphFormatError(str(root), ["no object could be imported from any scene. Fix: check objects/"])
    report.skipped = dict(run.skipped)
    if run.caption_how["missing"]:
        run.missing["caption"] = run.caption_how["missing"]
    report.missing = {k: v for k, v in run.missing.items() if v}
    if run.caption_how["part_base"]:
        report.notes.append(f"{run.caption_how['part_base']} part object(s) took their base asset's caption.")
    if not run.captions:
        report.notes.append("no --captions file: objects have no caption, so no 'text' array is written.")
    report.notes.append("edges: none (HSSD-hab scene instances hold no relations).")
    return scenes, report


def _wanted_scenes(root: Path, scene_ids: Sequence[str] | None) -> list[str]:
    """The scene ids to read: ``scene_ids`` (each checked against ``scenes/``), else every scene of the dataset.

    Raises:
        FileNotFoundError: no dataset folder.
        ValueError: no scene file, an unknown scene id (the closest one is offered), an unsafe scene file name.
    """
    if not root.is_dir():
        raise FileNotFoundError(
            f"--dataset {root}: no such folder. Fix: pass the hssd-hab dataset folder (it holds "
            "scenes/, objects/ and semantics/)."
        )
    available = list_scenes(root)
    if not available:
        raise ValueError(
            f"--dataset {root}: no scenes/*{SCENE_SUFFIX} file. Fix: pass the hssd-hab dataset folder "
            "(the one holding scenes/ and objects/)."
        )
    wanted = list(scene_ids) if scene_ids else available
    unknown = [s for s in wanted if s not in available]
    if unknown:
        import difflib

        hint = "; ".join(
            f"{s!r}: did you mean {difflib.get_close_matches(s, available, n=1)[0]!r}?"
            if difflib.get_close_matches(s, available, n=1)
            else repr(s)
            for s in unknown
        )
        raise ValueError(
            f"--scenes: no such scene in {root / 'scenes'} ({hint}). It has {len(available)} scenes, "
            f"e.g. {available[:5]}."
        )
    for s in wanted:
        if not _SCENE_ID_RE.match(s):
            raise ValueError(
                f"scene file name {s!r} is not a safe scene id (letters, digits, '_', '-', '.'); rename it."
            )
    return wanted


def _semantics(
    root: Path, semantics: str | Path | None, limits: InputLimits, report: ImportReport
) -> dict[str, dict[str, Any]]:
    """The semantics CSV (:func:`load_semantics`): ``semantics``, else ``root/semantics/objects.csv`` when present,
    else none (every category unknown; the report notes it)."""
    sem_path = Path(semantics) if semantics is not None else root / "semantics" / "objects.csv"
    if semantics is not None or sem_path.is_file():
        return load_semantics(sem_path, limits)
    report.notes.append(f"no semantics CSV ({sem_path} absent, no --semantics): every category is unknown.")
    return {}


@dataclass
class _Import:
    """What the scenes of one import share: the inputs, the asset cache, and the problems and counts so far.

    Attributes:
        configs: template name -> its object config (:func:`index_object_configs`).
        sem: asset id -> semantics row (:func:`load_semantics`).
        captions: asset key -> caption.
        problems: every problem found (place, what, fix); the import is refused when any.
        skipped / missing: reason -> objects skipped; field -> objects that lacked it.
        caption_how: how each object's caption was found (``lookup_caption``'s second value) -> objects.
        cache: template -> its :class:`_Asset`, or why it cannot be read.
    """

    root: Path
    configs: Mapping[str, Path]
    sem: Mapping[str, dict[str, Any]]
    captions: Mapping[str, str]
    skip_broken: bool
    limits: InputLimits
    problems: list[str] = field(default_factory=list)
    skipped: Counter[str] = field(default_factory=Counter)
    missing: Counter[str] = field(default_factory=Counter)
    caption_how: Counter[str] = field(default_factory=Counter)
    cache: dict[str, _Asset | str] = field(default_factory=dict)

    def asset(self, template: str) -> _Asset | str:
        """The asset of ``template`` (read once per import), or why it cannot be read."""
        if template not in self.cache:
            self.cache[template] = _load_asset(template, self.configs, self.limits)
        return self.cache[template]


def _read_scene(run: _Import, sid: str) -> Scene | None:
    """Scene ``sid`` with the objects that could be imported, or None (its problems are then in ``run``)."""
    spath = run.root / "scenes" / f"{sid}{SCENE_SUFFIX}"
    doc = read_json_file(spath, "scene instance", run.limits, fix="restore the scene instance file from the dataset")
    if not isinstance(doc, dict) or not isinstance(doc.get("object_instances", []), list):
        run.problems.append(
            f"{spath.name}: not a scene instance (a JSON object with an 'object_instances' list). "
            "Fix: restore the file from the dataset"
        )
        return None
    insts = doc.get("object_instances", [])
    if len(insts) > run.limits.max_elements:
        raise run.limits.refuse("max_elements", f"{spath}: too many object instances", len(insts))
    arts = doc.get("articulated_object_instances") or []
    if not isinstance(arts, list):
        run.problems.append(
            f"{spath.name}: 'articulated_object_instances' must be a list of articulated object instances, got "
            f"{type(arts).__name__}. Fix: restore the file from the dataset"
        )
        arts = []
    if arts:
        run.skipped["articulated object instance (URDF, not read)"] += len(arts)
    sem_cfg = run.root / "semantics" / "scenes" / f"{sid}{SEMANTIC_SUFFIX}"
    regions = _regions(sem_cfg, run.limits, run.problems) if sem_cfg.is_file() else []
    nodes: list[ObjectNode] = []
    for i, inst in enumerate(insts):
        node = _read_instance(run, i, inst, f"{spath.name}: object_instances[{i}]", regions)
        if node is not None:
            nodes.append(node)
    if nodes:
        used = {o.room for o in nodes if o.room}
        return Scene(
            sid,
            objects=nodes,
            rooms=[r for r, *_ in regions if r.room_id in used],
            meta={"source": SOURCE_NAME, "synthetic": False, "file": spath.name, "up_axis": "z (from Habitat's y up)"},
        )
    if not run.problems:
        run.problems.append(
            f"{spath.name}: no object could be imported ({len(insts)} object instances). "
            "Fix: check the scene file and the assets under objects/"
        )
    return None


def _pose(inst: Any, where: str) -> tuple[str, tuple[float, ...], tuple[float, ...], np.ndarray] | str:
    """(template, translation [3], rotation [4] (w, x, y, z), scale ``[3]``) of an object instance, or the problem."""
    if (
        not isinstance(inst, dict)
        or not isinstance(inst.get("template_name"), str)
        or not inst["template_name"].strip()
    ):
        return f"{where}: needs a 'template_name' (the asset's name). Fix: restore the scene file"
    template = _template_key(inst["template_name"].strip())
    t = _vec(inst.get("translation", [0, 0, 0]), 3)
    q = _vec(inst.get("rotation", [1, 0, 0, 0]), 4)
    nus = _vec(inst.get("non_uniform_scale", [1, 1, 1]), 3)
    us = inst.get("uniform_scale", 1.0)
    bad = [k for k, v in (("translation", t), ("rotation", q), ("non_uniform_scale", nus)) if v is None]
    if not is_number(us) or not _is_finite(us) or float(us) <= 0:
        bad.append("uniform_scale")
    if q is not None and not any(q):
        bad.append("rotation")
    if nus is not None and "non_uniform_scale" not in bad and min(nus) <= 0:  # a flat or mirrored box has no size
        bad.append("non_uniform_scale")
    if bad or t is None or q is None or nus is None:
        return (
            f"{where} ({template}): {', '.join(bad)} must be finite numbers (translation [x, y, z], "
            "rotation [w, x, y, z] not all zero, positive scales). Fix: correct the scene file"
        )
    return template, t, q, np.asarray(nus) * float(us)


def _read_instance(
    run: _Import, i: int, inst: Any, where: str, regions: Sequence[tuple[Room, np.ndarray, float, float]]
) -> ObjectNode | None:
    """The node of object instance ``i``, or None (a problem, or a skipped broken asset, is recorded in ``run``)."""
    pose = _pose(inst, where)
    if isinstance(pose, str):
        run.problems.append(pose)
        return None
    template, t, q, scale = pose
    asset = run.asset(template)
    if isinstance(asset, str):
        if run.skip_broken:
            run.skipped["asset not readable (config or GLB)"] += 1
        else:
            run.problems.append(f"{where} ({template}): {asset}")
        return None
    return _object_node(run, i, template, asset, (t, q, scale), regions)


def _object_node(
    run: _Import,
    i: int,
    template: str,
    asset: _Asset,
    pose: tuple[Sequence[float], Sequence[float], np.ndarray],
    regions: Sequence[tuple[Room, np.ndarray, float, float]],
) -> ObjectNode:
    """The node of a placed asset: its world box stored z up, labels, caption, room and extra fields.

    ``pose`` is (translation [3], rotation [4] (w, x, y, z), scale ``[3]``) in Habitat's frame (y up).
    """
    from frame_retrieval.importers.hssd_mini import lookup_caption, short_caption

    t, q, scale = pose
    corners = box_corners(asset.lo, asset.hi) * scale
    world = corners @ _quat_wxyz(q).T + np.asarray(t)
    lo, hi = world.min(axis=0), world.max(axis=0)
    c_h = (lo + hi) / 2.0
    center = (float(c_h[0]), float(-c_h[2]), float(c_h[1]))
    e = hi - lo
    size = (float(e[0]), float(e[2]), float(e[1]))
    own = (asset.hi - asset.lo) * scale  # upright, unrotated extent: (x, y up, z)
    row = run.sem.get(template) or run.sem.get(template.split("_part_")[0])
    category, labels = _asset_labels(run, template, asset, own, row)
    caption, how = lookup_caption(template, run.captions) if run.captions else ("", "missing")
    run.caption_how[how] += 1
    room = next(
        (
            r.room_id
            for r, poly, lo_y, hi_y in regions
            if lo_y - 0.5 <= c_h[1] <= hi_y and _inside(poly, float(c_h[0]), float(c_h[2]))
        ),
        None,
    )
    extra: dict[str, Any] = {
        "template_name": template,
        "glb": asset.glb.name,
        "materials": [m.name for m in asset.info.materials if m.name],
        "pbr": [
            {"name": m.name, "metallic": m.metallic, "roughness": m.roughness, "base_color": list(m.base_color)}
            for m in asset.info.materials
        ],
    }
    if row is not None and row.get("name"):
        extra["product_name"] = row["name"]
    if row is not None and row.get("super_category"):
        extra["super_category"] = row["super_category"]
    return ObjectNode(
        object_id=f"{template}@{i}",
        asset_id=template,
        category=category,
        labels=labels,
        center=center,
        size=size,
        room=room,
        caption=caption,
        short_caption=short_caption(caption) if caption else "",
        extra=extra,
    )


def _asset_labels(
    run: _Import, template: str, asset: _Asset, own: np.ndarray, row: Mapping[str, Any] | None
) -> tuple[str, dict[str, bool]]:
    """(category, labels) of an asset from its semantics row, its own extent ``own`` ``[3]`` (x, y up, z) and its
    GLB's named materials; counts what it lacks in ``run.missing``."""
    category = (row or {}).get("main_category") or UNKNOWN_CATEGORY
    if row is None:
        run.missing["semantics row"] += 1
    elif not row.get("main_category"):
        run.missing["main_category"] += 1
    parts = tuple(
        attr_rules.MaterialPart(m.name, roughness=m.roughness, metallic=m.metallic, weight=m.weight)
        for m in asset.info.materials
        if m.name
    )
    if not parts:
        run.missing["named materials"] += 1
    meta = attr_rules.AssetMeta(
        asset_id=template,
        category=category,
        dims=(float(own[0]), float(own[2]), float(own[1])),
        materials=parts,
        articulatable=(row or {}).get("articulatable"),
        super_category=(row or {}).get("super_category") or None,
    )
    labels = attr_rules.label_asset(meta)
    if category == UNKNOWN_CATEGORY:
        labels = {a: v for a, v in labels.items() if FAMILY_OF[a] not in ("fine_category", "super_category")}
    return category, labels


def import_hssd_hab(
    dataset: str | Path,
    out: str | Path,
    scene_ids: Sequence[str] | None = None,
    semantics: str | Path | None = None,
    captions_file: str | Path | None = None,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    skip_broken: bool = False,
    progress: bool = False,
    limits: InputLimits | None = None,
) -> ImportReport:
    """Import HSSD-hab scenes into the memory root at ``out`` (one scene per scene instance); returns the report.

    Arguments as :func:`read_hssd_hab`, plus ``captions_file`` (JSON asset key -> sentence) and the writing options of
    :func:`frame_retrieval.importers.plain_json.write_memory`.
    """
    from frame_retrieval.importers.hssd_mini import load_captions

    caps = load_captions(Path(captions_file)) if captions_file is not None else None
    scenes, report = read_hssd_hab(dataset, scene_ids, semantics, caps, skip_broken, limits)
    return write_import(
        scenes,
        out,
        report,
        SOURCE_NAME,
        text_encoder=text_encoder,
        force=force,
        append=append,
        progress=progress,
        dataset=Path(dataset).name,
    )


__all__ = [
    "SOURCE_NAME",
    "frame_change",
    "import_hssd_hab",
    "index_object_configs",
    "list_scenes",
    "load_semantics",
    "read_hssd_hab",
]

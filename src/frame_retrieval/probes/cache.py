"""Per-scene probe score cache ``S_s`` ``[n_objects, n_probe_attributes]`` (section 4: eager mode) and lazy scoring.

A cache lives in the scene as the array ``"cache.<probes.hash>"``; ``scene.meta["caches"]["cache.<hash>"]`` records
``{"attributes": [...], "input": kind, "probes_hash": hash, "object_ids": [...]}``. A cache is used only when its
name (hence the probes' hash), its columns, its input kind and its object ids all match the probes and the scene:
a cache of other probes is never used, and a cache whose objects no longer match is brought up to date by computing
rows only for the objects it lacks (objects removed are dropped; new ones are scored).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.probes.inputs import build_inputs, inputs_from_arrays
from frame_retrieval.probes.model import ProbeSet

logger = logging.getLogger(__name__)

CACHE_PREFIX = "cache."
CACHE_META_KEY = "caches"


def cache_name(probes: ProbeSet) -> str:
    """The scene array name of ``probes``' score cache: ``"cache.<probes.hash>"``."""
    return f"{CACHE_PREFIX}{probes.hash}"


def _meta(scene: Scene) -> dict[str, Any]:
    caches = scene.meta.setdefault(CACHE_META_KEY, {})
    if not isinstance(caches, dict):
        raise ValueError(
            f"Scene {scene.scene_id!r}: meta[{CACHE_META_KEY!r}] must be a dict; got {type(caches).__name__}."
        )
    return caches


def _store(scene: Scene, probes: ProbeSet, S: np.ndarray) -> np.ndarray:
    name = cache_name(probes)
    S = np.ascontiguousarray(S, dtype=np.float32)
    scene.arrays[name] = S
    _meta(scene)[name] = {
        "attributes": list(probes.attributes),
        "input": probes.input_kind,
        "probes_hash": probes.hash,
        "object_ids": scene.object_ids,
    }
    return S


def _is_subsequence(short: Sequence[str], long: Sequence[str]) -> bool:
    it = iter(long)
    return all(any(x == y for y in it) for x in short)


def cache_status(scene: Scene, probes: ProbeSet) -> str:
    """``"valid"``, ``"missing"``, ``"stale"`` (columns/input disagree: full recompute) or ``"outdated"`` (objects changed)."""
    name = cache_name(probes)
    info = scene.meta.get(CACHE_META_KEY, {}).get(name) if isinstance(scene.meta.get(CACHE_META_KEY), dict) else None
    arr = scene.arrays.get(name)
    return stored_cache_status(info, None if arr is None else arr.shape, scene.object_ids, probes)


def cache_info_matches(info: Any, probes: ProbeSet) -> bool:
    """Whether a cache's description (its entry in ``scene.meta["caches"]``) says it was computed by ``probes``:
    the same attributes, input kind and probe hash."""
    return (
        isinstance(info, dict)
        and info.get("attributes") == list(probes.attributes)
        and info.get("input") == probes.input_kind
        and info.get("probes_hash") == probes.hash
    )


def stored_cache_status(
    info: Any, shape: tuple[int, ...] | None, object_ids: Sequence[str], probes: ProbeSet
) -> str:
    """:func:`cache_status` from the parts a store holds, without the scene: the cache's entry in
    ``scene.meta["caches"]`` (``info``), the shape of its array (None: no array) and the scene's object ids."""
    if shape is None or not isinstance(info, dict):
        return "missing"
    if not cache_info_matches(info, probes) or len(shape) != 2 or shape[1] != probes.n_attributes:
        return "stale"
    if info.get("object_ids") == list(object_ids) and shape[0] == len(object_ids):
        return "valid"
    return "outdated"


def compute_cache(scene: Scene, probes: ProbeSet) -> np.ndarray:
    """Score every object with every probe and store the cache: ``[n_objects, n_probe_attributes]`` float32."""
    S = (
        probes.predict(build_inputs(scene, probes.input_kind))
        if scene.n_objects
        else np.zeros((0, probes.n_attributes), np.float32)
    )
    return _store(scene, probes, S)


def ensure_cache(scene: Scene, probes: ProbeSet) -> np.ndarray:
    """Eager mode: the scene's valid score cache for ``probes`` ``[n_objects, n_probe_attributes]``, computing what is missing.

    - valid cache: returned as is;
    - objects added or removed since: rows of objects still present are kept, only new objects are scored;
    - no cache for these probes (none, or only caches of other probes) or a mismatching one: computed from scratch.
    """
    status = cache_status(scene, probes)
    name = cache_name(probes)
    if status == "valid":
        return scene.arrays[name]
    if status in ("missing", "stale"):
        if status == "stale":
            logger.warning("scene %s: cache %s does not match the probes; recomputing", scene.scene_id, name[:18])
        return compute_cache(scene, probes)
    # outdated: objects changed since the cache was computed
    old = scene.arrays[name]
    old_ids: list[str] = list(scene.meta[CACHE_META_KEY][name].get("object_ids", []))
    ids = scene.object_ids
    if len(old_ids) != old.shape[0]:
        if old.shape[0] == len(ids) and _is_subsequence(ids, old_ids):
            old_ids = ids  # rows were dropped in step with Scene.remove_objects
        else:
            logger.warning("scene %s: cache %s rows do not map to objects; recomputing", scene.scene_id, name[:18])
            return compute_cache(scene, probes)
    row_of = {oid: i for i, oid in enumerate(old_ids)}
    new_rows = [i for i, oid in enumerate(ids) if oid not in row_of]
    S = np.empty((len(ids), probes.n_attributes), dtype=np.float32)
    keep = [i for i, oid in enumerate(ids) if oid in row_of]
    if keep:
        S[keep] = old[[row_of[ids[i]] for i in keep]]
    if new_rows:
        X = build_inputs(scene, probes.input_kind)[new_rows]
        S[new_rows] = probes.predict(X)
    logger.info("scene %s: cache updated incrementally (%d new rows)", scene.scene_id, len(new_rows))
    return _store(scene, probes, S)


def cached_scores(scene: Scene, probes: ProbeSet) -> np.ndarray | None:
    """The valid cache ``[n_objects, n_probe_attributes]`` or None (never a stale one; computes nothing)."""
    return scene.arrays[cache_name(probes)] if cache_status(scene, probes) == "valid" else None


def lazy_scores(scene: Scene, probes: ProbeSet, attributes: Sequence[str]) -> np.ndarray:
    """Lazy mode: evaluate only the probes of ``attributes`` on the scene: ``[n_objects, len(attributes)]``."""
    if not attributes or scene.n_objects == 0:
        return np.zeros((scene.n_objects, len(attributes)), dtype=np.float32)
    return probes.predict(build_inputs(scene, probes.input_kind), attributes=list(attributes))


def drop_caches(scene: Scene, keep: Iterable[ProbeSet] = ()) -> list[str]:
    """Remove every ``cache.*`` array (and its meta) except those of ``keep``; returns the names removed."""
    keep_names = {cache_name(p) for p in keep}
    gone = [n for n in scene.arrays if n.startswith(CACHE_PREFIX) and n not in keep_names]
    meta = scene.meta.get(CACHE_META_KEY)
    for n in gone:
        del scene.arrays[n]
    if isinstance(meta, dict):
        for n in [k for k in meta if k not in keep_names]:
            del meta[n]
    return gone


def add_objects(
    scene: Scene, nodes: Sequence[ObjectNode], rows: Mapping[str, np.ndarray], probes: Iterable[ProbeSet] = ()
) -> range:
    """Append objects and keep the score caches of ``probes`` up to date, scoring only the new objects.

    Args:
        scene: the scene, edited in place.
        nodes: new objects.
        rows: their input arrays (``"visual"``, ``"text"``, ...) ``[len(nodes), d]``; ``cache.*`` rows are computed here.
        probes: probe sets whose caches to maintain; caches of other probes present in the scene are dropped (they
            would be recomputed by :func:`ensure_cache` when those probes are used).
    Returns:
        the row indices of the new objects.
    """
    probes = list(probes)
    for p in probes:
        ensure_cache(scene, p)
    dropped = drop_caches(scene, keep=probes)
    if dropped:
        logger.info("scene %s: dropped %d cache(s) of other probes", scene.scene_id, len(dropped))
    full_rows = {k: v for k, v in rows.items() if not k.startswith(CACHE_PREFIX)}
    for p in probes:
        X = inputs_from_arrays(dict(full_rows), p.input_kind) if len(nodes) else np.zeros((0, p.input_dim), np.float32)
        full_rows[cache_name(p)] = p.predict(X) if len(nodes) else np.zeros((0, p.n_attributes), np.float32)
    out = scene.add_objects(nodes, full_rows)
    for p in probes:
        _meta(scene)[cache_name(p)]["object_ids"] = scene.object_ids
    return out


def remove_objects(scene: Scene, ids: Iterable[str]) -> np.ndarray:
    """Remove objects (and their cache rows) and keep every cache's object list in step; returns the kept old rows."""
    meta = scene.meta.get(CACHE_META_KEY)
    in_step = []
    if isinstance(meta, dict):
        ids_before = scene.object_ids
        for name, info in meta.items():
            arr = scene.arrays.get(name)
            if (
                isinstance(info, dict)
                and arr is not None
                and arr.shape[0] == len(ids_before)
                and info.get("object_ids") == ids_before
            ):
                in_step.append(name)
    kept = scene.remove_objects(ids)
    for name in in_step:
        scene.meta[CACHE_META_KEY][name]["object_ids"] = scene.object_ids
    return kept

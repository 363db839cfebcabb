"""Probe training and caching on stored data: a protocol's training pool and validation scenes, a memory root."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.probes.config import ProbeConfig
from frame_retrieval.probes.inputs import build_inputs, check_input_kind
from frame_retrieval.probes.model import REPORT_FILE, ProbeSet, write_json_atomic

logger = logging.getLogger(__name__)


def _encoders_of(meta: Mapping[str, Any]) -> dict[str, str]:
    """Encoder ids recorded in a scene's meta (``meta["encoders"]`` and any ``*_encoder`` key)."""
    out: dict[str, str] = {}
    enc = meta.get("encoders")
    if isinstance(enc, dict):
        out.update({str(k): str(v) for k, v in enc.items()})
    for k, v in meta.items():
        if k.endswith("_encoder") and isinstance(v, str):
            out[k[: -len("_encoder")]] = v
    return out


def collect_inputs(
    store: Any,
    scene_ids: Sequence[str],
    kind: str,
    object_ids: Mapping[str, Sequence[str]] | None = None,
    progress: bool = False,
) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """Stack probe inputs and labels over scenes.

    Args:
        store: a :class:`frame_retrieval.memory.store.MemoryStore`.
        scene_ids: scenes to read.
        kind: probe input kind.
        object_ids: scene id -> the object ids to keep (e.g. the asset-disjoint training pool); default all objects.
    Returns:
        (X ``[n, d]`` float32, Y ``[n, 47]`` int8, encoder ids).
    """
    from frame_retrieval._progress import progress_iter

    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    encoders: dict[str, str] = {}
    for sid in progress_iter(list(scene_ids), "probe training: loading scenes", "scene", enabled=progress):
        scene = store.load(sid)
        X = build_inputs(scene, kind)
        Y = scene.label_matrix()
        if object_ids is not None:
            want = set(object_ids.get(sid, ()))
            rows = [i for i, oid in enumerate(scene.object_ids) if oid in want]
            X, Y = X[rows], Y[rows]
        xs.append(X)
        ys.append(Y)
        encoders = encoders or _encoders_of(scene.meta)
    if not xs:
        raise ValueError("No scenes to read probe inputs from.")
    return np.concatenate(xs), np.concatenate(ys), encoders


def _memory_root(protocol: Any, protocol_dir: Path, memory: str | os.PathLike[str] | None) -> Path | str:
    from frame_retrieval.memory.db import memory_location

    if memory is not None:
        return memory_location(memory)
    recorded = protocol.memory_root
    if recorded is None:
        raise ValueError(
            f"The protocol in {protocol_dir} records no memory root; pass the memory directory explicitly (--memory DIR)."
        )
    root = memory_location(recorded)
    if isinstance(root, str):  # a postgresql:// URL
        return root
    if not root.is_absolute() and not root.exists() and (protocol_dir / root).exists():
        root = protocol_dir / root
    return root


def train_on_protocol(
    protocol: Any,
    store: Any,
    input_kind: str,
    config: ProbeConfig,
    out: str | os.PathLike[str] | None,
    progress: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> tuple[ProbeSet, dict[str, Any] | None]:
    """The one probe pipeline: train on a protocol's asset-disjoint training pool, save, report validation AP.

    Used by ``frame probes train`` (:func:`train_from_protocol`) and by every FRAME variant's fit inside
    ``frame bench`` (:func:`frame_retrieval.methods.frame.fit_probes`).

    Args:
        protocol: the loaded :class:`~frame_retrieval.protocol.model.Protocol`.
        store: the memory store the protocol was built on.
        input_kind: probe input kind (``"vis"``, ``"vt"``, ``"t"``).
        config: the probe hyper-parameters.
        out: where to write ``probes.safetensors``, ``manifest.json`` and ``report.json`` (None: keep in memory,
            no report).
        extra: provenance recorded in the manifest (``n_train_objects`` is added).

    Returns:
        (the probes, the validation report: :func:`frame_retrieval.probes.report.probe_report` on the protocol's
        validation scenes with ``train_seconds``, ``n_train_objects`` and ``synthetic``; None without ``out`` or
        without validation scenes).
    """
    from frame_retrieval.probes.report import probe_report
    from frame_retrieval.probes.train import train_probes

    check_input_kind(input_kind)
    pool = protocol.train_pool
    train_ids = [s for s in protocol.splits["train"] if s in pool]
    X, Y, encoders = collect_inputs(store, train_ids, input_kind, pool, progress)
    logger.info(
        "training pool: %d objects from %d scenes, input %s d=%d", X.shape[0], len(train_ids), input_kind, X.shape[1]
    )
    t0 = time.perf_counter()
    probes = train_probes(X, Y, config, progress=progress, input_kind=input_kind, encoders=encoders,
                          extra={**(extra or {}), "n_train_objects": int(X.shape[0])})
    train_s = time.perf_counter() - t0
    if out is None:
        return probes, None
    probes.save(out)
    val_ids = list(protocol.splits.get("val", []))
    if not val_ids:
        return probes, None
    X_val, Y_val, _ = collect_inputs(store, val_ids, input_kind, None, progress)
    report = probe_report(probes, X_val, Y_val)
    report["train_seconds"] = round(train_s, 2)
    report["n_train_objects"] = int(X.shape[0])
    report["synthetic"] = bool(getattr(protocol, "synthetic", False))
    write_json_atomic(Path(out) / REPORT_FILE, report)
    return probes, report


def train_from_protocol(
    protocol_dir: str | os.PathLike[str],
    input_kind: str,
    out: str | os.PathLike[str],
    config: ProbeConfig | None = None,
    progress: bool = False,
    memory: str | os.PathLike[str] | None = None,
) -> tuple[ProbeSet, dict[str, Any]]:
    """``frame probes train``: :func:`train_on_protocol` on a protocol folder and its (or the given) memory.

    Writes ``out/probes.safetensors``, ``out/manifest.json`` and ``out/report.json``.

    Returns:
        (the probes, the report dict).
    """
    from frame_retrieval.memory.db import location_key, open_reader
    from frame_retrieval.protocol.model import Protocol

    check_input_kind(input_kind)
    pdir = Path(protocol_dir)
    protocol = Protocol.load(pdir)
    root = _memory_root(protocol, pdir, memory)
    store = open_reader(root)
    pool = protocol.train_pool
    extra = {
        "protocol": str(pdir.resolve()),
        "memory_root": location_key(root),
        "memory_hash": protocol.memory_hash,
        "n_train_scenes": len([s for s in protocol.splits["train"] if s in pool]),
    }
    probes, report = train_on_protocol(protocol, store, input_kind, config or ProbeConfig(), out, progress, extra)
    if report is None:
        raise ValueError(f"The protocol in {pdir} has no validation scenes to report the probes' AP on.")
    return probes, report


def cache_memory(
    memory: str | os.PathLike[str],
    probes_dir: str | os.PathLike[str],
    scene_ids: Sequence[str] | None = None,
    progress: bool = False,
) -> dict[str, int]:
    """Eager ingestion: compute (or update) every scene's score cache for the probes and save the scenes.

    Returns ``{"scenes": n, "objects": n, "computed": scenes whose cache was not already valid}``.
    """
    from frame_retrieval._progress import progress_iter
    from frame_retrieval.memory.db import DbStore, open_reader
    from frame_retrieval.memory.store import CACHE_META_KEY
    from frame_retrieval.probes.cache import cache_name, cache_status, ensure_cache

    probes = ProbeSet.load(probes_dir)
    name = cache_name(probes)
    store = open_reader(memory)
    ids = list(scene_ids) if scene_ids is not None else store.scene_ids()
    n_obj = 0
    to_save = []  # every scene is read and scored before any is written: a bad scene leaves the memory untouched
    for sid in progress_iter(ids, "caching scores", "scene", enabled=progress, leave=True):
        scene = store.load(sid)
        if cache_status(scene, probes) != "valid":
            ensure_cache(scene, probes)
            to_save.append(scene)
        n_obj += scene.n_objects
    if to_save and isinstance(store, DbStore):
        # a database stores only the cache rows (one transaction for all scenes), not whole scenes again
        store.update_caches(
            (s.scene_id, name, s.meta[CACHE_META_KEY][name], s.arrays[name], None) for s in to_save
        )
    elif to_save:
        store.save_many(to_save)
    if isinstance(store, DbStore):
        store.close()
    return {"scenes": len(ids), "objects": n_obj, "computed": len(to_save)}

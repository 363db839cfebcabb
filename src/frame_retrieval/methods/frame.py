"""FRAME: decomposition -> learned attribute probes -> cached evidence -> weighted average (section 4 of the paper).

Registered variants (all share this module):

============================  =======  ==================  ==========================================
name                          input    decomposer          what it is
============================  =======  ==================  ==========================================
``frame-vis``                 vis      lexicon (default)   FRAME-Vis: probes on the visual embedding
``frame-vt``                  vt       lexicon             FRAME-VT: [l2norm(visual); l2norm(text)]
``frame-oracle-vis``          vis      oracle              ground-truth decomposition (analysis only)
``frame-t``                   t        lexicon             text-only memories: probes on captions
``frame-oracle-t``            t        oracle              text-only, ground-truth decomposition
============================  =======  ==================  ==========================================

The paper decomposes with gpt-4o-mini; our embedded default is the offline lexicon decomposer
(:mod:`frame_retrieval.queries`). ``decomposer="llm"`` uses any configured OpenAI-compatible endpoint.

Probes are trained once per (input kind, memory, training pool, probe config) and shared by every variant that
needs them (``frame-vis`` and ``frame-oracle-vis`` use the same probes), cached under
``train.resources["probes_dir"]`` when given. Scoring uses the eager per-scene cache S_s.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods.base import RankResult, TrainingData, check_is_fitted
from frame_retrieval.methods.registry import ATTRIBUTE_COMPOSITIONAL, register

logger = logging.getLogger(__name__)

_INPUT_ARRAYS = {"vis": frozenset({"visual"}), "vt": frozenset({"visual", "text"}), "t": frozenset({"text"})}


def probe_key(train: TrainingData, input_kind: str, config: dict[str, Any]) -> str:
    """Stable key of the probes a fit would train: memory content, training pool, input kind and probe config."""
    store_hash = train.store.content_hash() if train.store is not None else None
    pool = train.protocol.train_pool if train.protocol is not None else {}
    doc = {
        "memory": store_hash,
        "pool": hashlib.sha256(json.dumps(pool, sort_keys=True).encode()).hexdigest(),
        "val": list(train.protocol.splits.get("val", [])) if train.protocol is not None else [],
        "input": input_kind,
        "config": config,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def fit_probes(train: TrainingData, input_kind: str, seed: int, progress: bool = False) -> Any:
    """Train (or load from ``resources["probes_dir"]``) the probes of ``input_kind`` on the training pool.

    The validation report (per-attribute AP on the protocol's validation scenes) is written beside the probes.

    Returns:
        the :class:`~frame_retrieval.probes.ProbeSet`.
    """
    from frame_retrieval.probes import ProbeConfig, ProbeSet, probe_report
    from frame_retrieval.probes.model import REPORT_FILE, write_json_atomic
    from frame_retrieval.probes.pipeline import collect_inputs

    cfg_kwargs: dict[str, Any] = {"seed": seed}
    if train.config.get("epochs"):
        cfg_kwargs["epochs"] = int(train.config["epochs"])
    cfg = ProbeConfig(**cfg_kwargs)
    key = probe_key(train, input_kind, cfg.to_dict())
    probes_dir = train.resources.get("probes_dir")
    target = Path(probes_dir) / f"{input_kind}-{key}" if probes_dir else None
    if target is not None and (target / "manifest.json").exists():
        logger.info("reusing probes %s", target)
        return ProbeSet.load(target)
    protocol, store = train.protocol, train.store
    if protocol is None or store is None:
        raise ValueError("FRAME needs TrainingData.protocol and .store to train its probes.")
    pool = protocol.train_pool
    train_ids = [s for s in protocol.splits["train"] if s in pool]
    X, Y, encoders = collect_inputs(store, train_ids, input_kind, pool, progress)
    from frame_retrieval.probes import train_probes

    t0 = time.perf_counter()
    probes = train_probes(X, Y, cfg, progress=progress, input_kind=input_kind, encoders=encoders,
                          extra={"n_train_objects": int(X.shape[0]), "probe_key": key})
    train_s = time.perf_counter() - t0
    if target is not None:
        probes.save(target)
        val_ids = list(protocol.splits.get("val", []))
        if val_ids:
            X_val, Y_val, _ = collect_inputs(store, val_ids, input_kind, None, False)
            report = probe_report(probes, X_val, Y_val)
            report["train_seconds"] = round(train_s, 2)
            report["n_train_objects"] = int(X.shape[0])
            report["synthetic"] = bool(getattr(protocol, "synthetic", False))
            write_json_atomic(target / REPORT_FILE, report)
    return probes


class FrameRetriever:
    """FRAME with learned probes.

    Args:
        input_kind: ``"vis"``, ``"vt"`` or ``"t"`` (probe input, see :mod:`frame_retrieval.probes.inputs`).
        decomposer: ``"lexicon"`` (default), ``"llm"`` or ``"oracle"`` (ground truth: reads the composition name).
        name: registry name (for messages and results).
    """

    def __init__(self, input_kind: str = "vis", decomposer: str = "lexicon", name: str = "frame-vis") -> None:
        self.input_kind = input_kind
        self.decomposer = decomposer
        self.name = name
        self.needs = _INPUT_ARRAYS[input_kind] | frozenset({"probes"})

    def fit(self, train: TrainingData) -> FrameRetriever:
        from frame_retrieval.queries import get_decomposer

        self.probes_ = fit_probes(train, self.input_kind, train.seed, bool(train.config.get("progress", False)))
        shared = train.resources.get("decomposer")
        if shared is not None and getattr(shared, "name", "") == self.decomposer:
            self.decomposer_ = shared
        else:
            self.decomposer_ = get_decomposer(self.decomposer)
        self.columns_ = list(self.probes_.attributes)
        self._scene_cache: dict[str, tuple[int, np.ndarray]] = {}
        return self

    def _scores(self, scene: Scene) -> np.ndarray:
        """The eager cache S_s ``[n_objects, n_probe_attributes]`` (computed once per scene object)."""
        from frame_retrieval.probes import ensure_cache

        hit = self._scene_cache.get(scene.scene_id)
        if hit is not None and hit[0] == id(scene):
            return hit[1]
        S = ensure_cache(scene, self.probes_)
        self._scene_cache[scene.scene_id] = (id(scene), S)
        return S

    def _score(self, S: np.ndarray, decomposition: Any) -> np.ndarray:
        """Scores ``[n_objects]`` from the cached matrix ``S`` ``[n_objects, len(columns_)]``: the paper's rule.

        The one step a scoring-rule variant (:mod:`frame_retrieval.methods.frame_rules`) replaces.
        """
        from frame_retrieval.retrieval import score_objects

        return score_objects(S, self.columns_, decomposition)

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        """Rank every object of ``scene`` through :func:`frame_retrieval.retrieval.run_query` (the query path
        ``frame query`` and the service use), with this variant's scoring rule (:meth:`_score`)."""
        from frame_retrieval.retrieval import run_query

        check_is_fitted(self, "probes_")
        S = self._scores(scene)  # ingestion-time work, not part of the per-query latency
        text = composition if self.decomposer == "oracle" else query
        # nothing recognised: run_query gives zeros, so the scene order is kept (documented)
        run = run_query(scene, self.probes_, text, self.decomposer_, top_k=None, scores=S, score_fn=self._score,
                        build_answer=False)
        t0 = time.perf_counter()
        result = RankResult.from_scores(scene.object_ids, run.scores)
        result.decompose_ms = run.decompose_ms
        result.score_ms = run.rank_ms + (time.perf_counter() - t0) * 1e3
        return result


def _factory(input_kind: str, decomposer: str, name: str) -> Any:
    def make(**kwargs: Any) -> FrameRetriever:
        kwargs.setdefault("input_kind", input_kind)
        kwargs.setdefault("decomposer", decomposer)
        kwargs.setdefault("name", name)
        return FrameRetriever(**kwargs)

    return make


register("frame-vis", _factory("vis", "lexicon", "frame-vis"), ATTRIBUTE_COMPOSITIONAL, "FRAME-Vis",
         "FRAME: lexicon decomposition, learned probes on the visual embedding, cached evidence")
register("frame-vt", _factory("vt", "lexicon", "frame-vt"), ATTRIBUTE_COMPOSITIONAL, "FRAME-VT",
         "FRAME on [l2norm(visual); l2norm(caption text)]")
register("frame-oracle-vis", _factory("vis", "oracle", "frame-oracle-vis"), ATTRIBUTE_COMPOSITIONAL,
         "FRAME-Vis (oracle decomposition)", "ground-truth decomposition: isolates readout error from decomposition error")
register("frame-t", _factory("t", "lexicon", "frame-t"), ATTRIBUTE_COMPOSITIONAL, "FRAME-T",
         "FRAME on caption embeddings only (text-only memories)")
register("frame-oracle-t", _factory("t", "oracle", "frame-oracle-t"), ATTRIBUTE_COMPOSITIONAL,
         "FRAME-T (oracle decomposition)", "text-only FRAME with ground-truth decomposition")

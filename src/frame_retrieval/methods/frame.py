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


def fit_probes(train: TrainingData, input_kind: str, epochs: int | None = None, method: str = "frame") -> Any:
    """Train (or load from ``resources.probes_dir``) the probes of ``input_kind`` on the training pool.

    Training is :func:`frame_retrieval.probes.pipeline.train_on_protocol` (the pipeline of ``frame probes train``),
    which writes the validation report beside the probes.

    Args:
        train: the fit's data; its seed seeds the probes, its settings give the run's epochs and progress.
        input_kind: ``"vis"``, ``"vt"`` or ``"t"``.
        epochs: the method's own epochs (wins over the run's, see :mod:`frame_retrieval.methods.settings`);
            None: the run's setting, else the paper's 80 (``ProbeConfig.epochs``).
        method: the method's name, for messages.

    Returns:
        the :class:`~frame_retrieval.probes.ProbeSet`.
    """
    from frame_retrieval.probes import ProbeConfig, ProbeSet
    from frame_retrieval.probes.pipeline import train_on_protocol

    cfg = ProbeConfig(seed=train.seed, epochs=train.config.epochs_for(epochs, ProbeConfig.epochs, method))
    key = probe_key(train, input_kind, cfg.to_dict())
    probes_dir = train.resources.probes_dir
    target = probes_dir / f"{input_kind}-{key}" if probes_dir is not None else None
    if target is not None and (target / "manifest.json").exists():
        logger.info("reusing probes %s", target)
        return ProbeSet.load(target)
    if train.protocol is None or train.store is None:
        raise ValueError("FRAME needs TrainingData.protocol and .store to train its probes.")
    probes, _ = train_on_protocol(train.protocol, train.store, input_kind, cfg, target, train.config.progress,
                                  extra={"probe_key": key})
    return probes


class FrameRetriever:
    """FRAME with learned probes.

    Args:
        input_kind: ``"vis"``, ``"vt"`` or ``"t"`` (probe input, see :mod:`frame_retrieval.probes.inputs`).
        decomposer: ``"lexicon"`` (default), ``"llm"`` or ``"oracle"`` (ground truth: reads the composition name).
        name: registry name (for messages and results).
        epochs: probe training epochs; None (default) takes the run's setting, else the paper's 80 (the
            precedence of :mod:`frame_retrieval.methods.settings`).
    """

    def __init__(
        self, input_kind: str = "vis", decomposer: str = "lexicon", name: str = "frame-vis", epochs: int | None = None
    ) -> None:
        self.input_kind = input_kind
        self.decomposer = decomposer
        self.name = name
        self.epochs = epochs
        self.needs = probe_needs(input_kind)

    def fit(self, train: TrainingData) -> FrameRetriever:
        from frame_retrieval.queries import get_decomposer

        self.probes_ = fit_probes(train, self.input_kind, self.epochs, self.name)
        shared = train.resources.decomposer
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


#: registry input kind of each probe input kind (``t``: the text-only variants).
REGISTRY_INPUT_KINDS = {"vis": "visual", "vt": "visual", "t": "text-only"}


def probe_needs(input_kind: str) -> frozenset[str]:
    """What a FRAME variant on probe input ``input_kind`` reads: the input's scene arrays and trained probes."""
    return _INPUT_ARRAYS[input_kind] | frozenset({"probes"})


def register_variant(name: str, input_kind: str, decomposer: str, paper_name: str, description: str) -> None:
    """Register one FRAME variant (its needs and input kind follow from ``input_kind``)."""
    register(name, _factory(input_kind, decomposer, name), ATTRIBUTE_COMPOSITIONAL, paper_name, description,
             needs=probe_needs(input_kind), input_kind=REGISTRY_INPUT_KINDS[input_kind])


register_variant("frame-vis", "vis", "lexicon", "FRAME-Vis",
                 "FRAME: lexicon decomposition, learned probes on the visual embedding, cached evidence")
register_variant("frame-vt", "vt", "lexicon", "FRAME-VT", "FRAME on [l2norm(visual); l2norm(caption text)]")
register_variant("frame-oracle-vis", "vis", "oracle", "FRAME-Vis (oracle decomposition)",
                 "ground-truth decomposition: isolates readout error from decomposition error")
register_variant("frame-t", "t", "lexicon", "FRAME-T", "FRAME on caption embeddings only (text-only memories)")
register_variant("frame-oracle-t", "t", "oracle", "FRAME-T (oracle decomposition)",
                 "text-only FRAME with ground-truth decomposition")

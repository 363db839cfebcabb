"""The benchmark harness: fit each method on the training pool, rank every query-scene pair, write result files.

One run maps (scene_id, query_id) to a ranking; the harness stores, per pair, the rank of every target plus the
decomposition and scoring wall-clock times (:mod:`frame_retrieval.bench.results`). Reports read only these files,
so re-rendering never reruns a method. With ``only_missing=True`` a method/split whose result file exists with
the same hashes (memory, protocol, method config) is not rerun.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from frame_retrieval.bench.results import (
    ResultFile,
    ResultMeta,
    config_hash,
    machine_info,
    make_row,
    missing,
    save_result,
)
from frame_retrieval.methods.base import TrainingData, unmet_needs

logger = logging.getLogger(__name__)

#: Methods ``frame bench`` runs by default: every registered method that needs no LLM endpoint.
DEFAULT_EXCLUDE_NEEDS = frozenset({"llm"})


@dataclass
class BenchConfig:
    """Settings of one harness run.

    Attributes:
        splits: which splits to evaluate (the paper's main table is ``test``; ``val`` is for diagnostics).
        quick: fewer epochs (``epochs`` below) for a smoke run.
        epochs: epoch override for every learned method (None = each method's paper default).
        seed: seed of every stochastic part of every fit.
        text_encoder: query/caption text encoder spec (None = the memory's own encoder, the bundled MiniLM).
        only_missing: skip method/splits whose results exist with the same hashes.
        progress: progress bars (only on a terminal).
        max_scenes: evaluate at most this many scenes per split (None = all; for smoke tests).
    """

    splits: tuple[str, ...] = ("test",)
    quick: bool = False
    epochs: int | None = None
    seed: int = 0
    text_encoder: str | None = None
    only_missing: bool = True
    progress: bool = True
    max_scenes: int | None = None
    method_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)

    def fit_config(self) -> dict[str, Any]:
        """What methods see as ``TrainingData.config``."""
        cfg: dict[str, Any] = {"quick": self.quick, "progress": self.progress}
        if self.epochs is not None:
            cfg["epochs"] = self.epochs
        return cfg


def build_resources(protocol: Any, store: Any, config: BenchConfig, probes_dir: Path) -> dict[str, Any]:
    """The shared resources (encoders, decomposer, probe cache folder) for a protocol's memory.

    - ``text_encoder``: the encoder the memory's captions were embedded with (recorded in its meta), unless
      ``config.text_encoder`` names another one (methods then fail clearly on the mismatch);
    - ``visual_text_encoder``: the embedded world's simulated text tower when the memory is a world;
    - ``decomposer``: the lexicon decomposer;
    - ``llm``: an OpenAI-compatible client when an endpoint is configured (``FRAME_LLM_BASE_URL``), for the
      LLM-mediated baselines; absent otherwise, so those methods are skipped with the reason.
    """
    from frame_retrieval.encoders import load_text_encoder
    from frame_retrieval.encoders.loader import spec_of_recorded
    from frame_retrieval.queries import get_decomposer

    res: dict[str, Any] = {"probes_dir": probes_dir, "decomposer": get_decomposer("lexicon")}
    meta = store.meta if store is not None else {}
    spec = config.text_encoder
    if spec is None:
        spec = spec_of_recorded(str(meta.get("text_encoder", "") or ""))
    res["text_encoder"] = load_text_encoder(spec)
    from frame_retrieval.llm import LLMClient, LLMConfigError

    with contextlib.suppress(LLMConfigError):
        res["llm"] = LLMClient.from_config()
    root = protocol.memory_root
    if isinstance(root, Path) and (root / "world.json").exists():
        from frame_retrieval.world import load_visual_text_tower

        res["visual_text_encoder"] = load_visual_text_tower(root)
    return res


def default_methods(available_resources: Iterable[str], text_only: bool = False) -> list[str]:
    """The methods ``frame bench`` runs when none are named.

    Every registered method whose resources are available, except those needing an LLM
    (:data:`DEFAULT_EXCLUDE_NEEDS`: they cost money and time per query; name them with ``--methods``). On a memory
    with visual embeddings the text-only variants (``*-t``) are left out; on a text-only memory they are the ones
    that can run together with the other caption-only methods (the visual ones are left out; name them with
    ``--methods`` to get a skipped result that states the reason).
    """
    from frame_retrieval.methods.base import RESOURCE_NEEDS
    from frame_retrieval.methods.registry import get_method, list_methods

    have = set(available_resources) | {"probes"}
    out = []
    for name in list_methods():
        needs = get_method(name).needs
        if needs & DEFAULT_EXCLUDE_NEEDS or not (needs & RESOURCE_NEEDS) <= have:
            continue
        if (text_only and "visual" in needs) or (not text_only and name.endswith("-t")):
            continue
        out.append(name)
    return out


def run_bench(
    protocol_dir: str | Path,
    methods: Sequence[str] | None,
    out: str | Path,
    config: BenchConfig | None = None,
    on_method: Callable[[str, str], None] | None = None,
    fold: int | None = None,
) -> list[ResultFile]:
    """Fit and evaluate ``methods`` on a protocol; write ``out/<method>/<split>.json``; return the new results.

    Args:
        protocol_dir: a protocol folder (``frame protocol build``).
        methods: registry names (None = :func:`default_methods`).
        out: the results folder (also holds ``probes/``, the probe cache shared by FRAME variants).
        config: run settings.
        on_method: callback ``(method, status)`` for progress messages (``"fit"``, ``"skip"``, ``"done"``, ...).
        fold: the fold number when ``protocol_dir`` is one fold of a k-fold protocol (recorded in the results).

    Objects whose target status is unknown for a pair (``Pair.unknown``: real data with missing labels) are left
    out of that pair's ranking before scoring the metrics, so a method is neither rewarded nor punished for them.
    """
    from frame_retrieval.memory.db import open_reader
    from frame_retrieval.methods.registry import get_method, get_spec
    from frame_retrieval.protocol import Protocol

    cfg = config or BenchConfig()
    note = on_method or (lambda m, s: logger.info("%s: %s", m, s))
    protocol = Protocol.load(protocol_dir)
    if protocol.memory_root is None:
        raise ValueError(f"The protocol in {protocol_dir} records no memory root; rebuild it with `frame protocol build`.")
    store = open_reader(protocol.memory_root)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    resources = build_resources(protocol, store, cfg, out / "probes")
    first = store.load(store.scene_ids()[0]) if store.scene_ids() else None
    text_only = first is not None and "visual" not in first.arrays
    names = list(methods) if methods else default_methods(resources, text_only)
    for n in names:
        get_spec(n)  # fail early, with the did-you-mean message, on an unknown name

    base_hashes = {
        "memory": store.content_hash(),
        "protocol": str(protocol.meta.get("hash", "")) or None,
    }

    def hashes_of(method: str) -> dict[str, str | None]:
        kw = cfg.method_kwargs.get(method, {})
        fit_cfg = {k: v for k, v in cfg.fit_config().items() if k != "progress"}
        return {**base_hashes, "config": config_hash({"fit": fit_cfg, "kwargs": kw, "seed": cfg.seed,
                                                      "text_encoder": resources["text_encoder"].name,
                                                      "max_scenes": cfg.max_scenes})}

    todo = {(m.method, m.split) for m in missing(names, cfg.splits, out, hashes_of, folds=(fold,))} if cfg.only_missing else {
        (n, s) for n in names for s in cfg.splits
    }
    seen = tuple(protocol.seen_compositions)
    train = TrainingData(
        protocol=protocol,
        store=store,
        train_pool=[(s, o) for s, ids in protocol.train_pool.items() for o in ids],
        seen_compositions=seen,
        query_forms={c: tuple(q.text for q in protocol.queries_for(c)) for c in seen},
        seed=cfg.seed,
        config=cfg.fit_config(),
        resources=resources,
    )
    scene_cache: dict[str, Any] = {}

    def scene(sid: str) -> Any:
        if sid not in scene_cache:
            scene_cache[sid] = store.load(sid)
        return scene_cache[sid]

    produced: list[ResultFile] = []
    for name in names:
        splits = [s for s in cfg.splits if (name, s) in todo]
        if not splits:
            note(name, "up to date (only-missing mode)")
            continue
        spec = get_spec(name)
        method = get_method(name, **cfg.method_kwargs.get(name, {}))
        probe_scene = scene(protocol.splits[splits[0]][0])
        unmet = unmet_needs(method, probe_scene, set(resources) | {"probes"})
        meta_common: dict[str, Any] = {
            "method": name,
            "hashes": hashes_of(name),
            "config": {"fit": train.config, "kwargs": cfg.method_kwargs.get(name, {}), "seed": cfg.seed},
            "synthetic": bool(protocol.synthetic),
            "group": spec.group,
            "paper_name": spec.paper_name,
            "machine": machine_info(),
        }
        if unmet:
            reason = unmet_reason(unmet)
            note(name, f"skipped: {reason}")
            for split in splits:
                res = ResultFile(meta=ResultMeta(split=split, skipped=reason, fold=fold, **meta_common), rows=[])
                save_result(res, out)
                produced.append(res)
            continue
        note(name, "fit")
        t0 = time.perf_counter()
        method.fit(train)
        fit_s = time.perf_counter() - t0
        for split in splits:
            pairs = protocol.pairs(split)
            if cfg.max_scenes is not None:
                keep = set(protocol.splits[split][: cfg.max_scenes])
                pairs = [p for p in pairs if p.scene_id in keep]
            rows = []
            total = sum(p.n_pairs for p in pairs)
            t1 = time.perf_counter()
            with _ranking_progress(total, cfg.progress, f"{name} [{split}]") as bar:
                for pair in pairs:
                    sc = scene(pair.scene_id)
                    drop = set(pair.unknown)
                    for qid in pair.query_ids:
                        text = protocol.query(qid).text
                        rr = method.rank(sc, text, pair.composition)
                        ranked = [o for o in rr.object_ids if o not in drop] if drop else rr.object_ids
                        rows.append(make_row(pair.scene_id, pair.composition, pair.cls, qid, ranked,
                                             pair.targets, rr.decompose_ms, rr.score_ms, query=text))
                        bar.update(1)
            extra: dict[str, Any] = {"fit_seconds": round(fit_s, 3), "eval_seconds": round(time.perf_counter() - t1, 3)}
            probes = getattr(method, "probes_", None)
            if probes is not None:  # FRAME variants: which probes produced these rankings
                extra["probes_hash"] = probes.hash
                extra["probe_attributes"] = len(probes.attributes)
            res = ResultFile(meta=ResultMeta(split=split, extra=extra, fold=fold, **meta_common), rows=rows)
            save_result(res, out)
            produced.append(res)
            note(name, f"{split}: {len(rows)} query-scene pairs")
    return produced


#: How to provide each need a method may lack (said in its skip reason).
NEED_FIXES: dict[str, str] = {
    "llm": "an OpenAI-compatible LLM endpoint: set FRAME_LLM_BASE_URL (e.g. https://api.openai.com/v1 or "
    "http://localhost:8000/v1; FRAME_LLM_MODEL and FRAME_LLM_API_KEY as needed) and rerun",
    "visual": "visual embeddings in the memory (this one is text-only: its objects have no 'visual' array)",
    "text": "caption embeddings in the memory (its objects have no 'text' array)",
    "visual_text_encoder": "the visual text tower of the embedded world (only worlds built by `frame world build` "
    "have one)",
}


def unmet_reason(unmet: Iterable[str]) -> str:
    """The skip reason of a method whose needs ``unmet`` are not provided, with how to provide each one."""
    names = sorted(unmet)
    fixes = [f"{n}: {NEED_FIXES[n]}" for n in names if n in NEED_FIXES]
    reason = f"needs {', '.join(names)}, which this memory/configuration does not provide"
    return reason + (f" ({'; '.join(fixes)})" if fixes else "")


def _ranking_progress(total: int, enabled: bool, desc: str) -> Any:
    """The ranking progress of one method and split (a bar on a terminal, plain lines in a log)."""
    from frame_retrieval._progress import Progress

    return Progress(total, f"{desc} ranking", "query-scene pair", enabled)


def probe_reports_in(results_dir: str | Path) -> dict[str, Path]:
    """``{input_kind: report.json}`` of the probes trained during a run (newest per kind)."""
    found: dict[str, Path] = {}
    root = Path(results_dir) / "probes"
    if not root.is_dir():
        return found
    for rep in sorted(root.glob("*/report.json"), key=lambda p: p.stat().st_mtime):
        kind = rep.parent.name.split("-", 1)[0]
        found[kind] = rep
    return found

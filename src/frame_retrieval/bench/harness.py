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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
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
from frame_retrieval.methods.registry import MethodSpec
from frame_retrieval.methods.settings import QUICK_EPOCHS, FitSettings, Resources, check_epochs

logger = logging.getLogger(__name__)

#: Methods ``frame bench`` runs by default: every registered method that needs no LLM endpoint.
DEFAULT_EXCLUDE_NEEDS = frozenset({"llm"})


@dataclass(frozen=True)
class BenchConfig:
    """Settings of one harness run, validated on construction.

    Attributes:
        splits: which splits to evaluate (the paper's main table is ``test``; ``val`` is for diagnostics).
        quick: a smoke run: every learned method trains :data:`~frame_retrieval.methods.settings.QUICK_EPOCHS`
            epochs unless ``epochs`` is given.
        epochs: epochs of every learned method not given its own in ``method_kwargs`` (None = each method's
            paper default, or ``QUICK_EPOCHS`` with ``quick``); see :mod:`frame_retrieval.methods.settings`.
        seed: seed of every stochastic part of every fit.
        text_encoder: query/caption text encoder spec (None = the memory's own encoder, the bundled MiniLM).
        only_missing: skip method/splits whose results exist with the same hashes.
        progress: progress bars (only on a terminal).
        max_scenes: evaluate at most this many scenes per split (None = all; for smoke tests).
        method_kwargs: method name -> constructor arguments (they win over the run's settings).
    """

    splits: tuple[str, ...] = ("test",)
    quick: bool = False
    epochs: int | None = None
    seed: int = 0
    text_encoder: str | None = None
    only_missing: bool = True
    progress: bool = True
    max_scenes: int | None = None
    method_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        splits = tuple(self.splits)
        bad = [s for s in splits if s not in SPLITS]
        if bad or not splits:
            raise ValueError(f"The splits to evaluate (--splits) are 'val', 'test' or 'val,test'; got {','.join(splits)!r}.")
        object.__setattr__(self, "splits", splits)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"BenchConfig.seed must be an integer >= 0; got {self.seed!r}.")
        if self.max_scenes is not None and (isinstance(self.max_scenes, bool) or not isinstance(self.max_scenes, int)
                                            or self.max_scenes < 1):
            raise ValueError(f"BenchConfig.max_scenes must be None or an integer >= 1; got {self.max_scenes!r}.")
        if self.epochs is not None:
            check_epochs(self.epochs, "The epochs of every learned method (--epochs)")

    def fit_settings(self) -> FitSettings:
        """What methods see as ``TrainingData.config`` (resolved once: ``quick`` implies ``QUICK_EPOCHS``)."""
        epochs = self.epochs if self.epochs is not None else (QUICK_EPOCHS if self.quick else None)
        return FitSettings(epochs=epochs, quick=self.quick, progress=self.progress)

    def with_splits(self, splits: Sequence[str]) -> BenchConfig:
        """A copy evaluating ``splits``."""
        return replace(self, splits=tuple(splits))


#: The splits a run can evaluate.
SPLITS: tuple[str, ...] = ("val", "test")


def build_resources(protocol: Any, store: Any, config: BenchConfig, probes_dir: Path) -> Resources:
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

    meta = store.meta if store is not None else {}
    spec = config.text_encoder
    if spec is None:
        spec = spec_of_recorded(str(meta.get("text_encoder", "") or ""))
    from frame_retrieval.llm import LLMClient, LLMConfigError

    llm = None
    with contextlib.suppress(LLMConfigError):
        llm = LLMClient.from_config()
    tower = None
    root = protocol.memory_root
    if isinstance(root, Path) and (root / "world.json").exists():
        from frame_retrieval.world import load_visual_text_tower

        tower = load_visual_text_tower(root)
    return Resources(text_encoder=load_text_encoder(spec), visual_text_encoder=tower,
                     decomposer=get_decomposer("lexicon"), llm=llm, probes_dir=probes_dir)


def default_methods(available_resources: Iterable[str], text_only: bool = False) -> list[str]:
    """The methods ``frame bench`` runs when none are named, read from the registry's specs (none is built).

    Every registered method whose resources are available, except those needing an LLM
    (:data:`DEFAULT_EXCLUDE_NEEDS`: they cost money and time per query; name them with ``--methods``), and only
    those made for this kind of memory (:data:`~frame_retrieval.methods.registry.INPUT_KINDS`): on a memory with
    visual embeddings the ``"visual"`` and ``"caption"`` methods, on a text-only memory the ``"caption"`` and
    ``"text-only"`` ones (name others with ``--methods`` to get a skipped result that states the reason).
    """
    from frame_retrieval.methods.base import RESOURCE_NEEDS
    from frame_retrieval.methods.registry import all_specs

    have = set(available_resources) | {"probes"}
    kinds = {"caption", "text-only"} if text_only else {"visual", "caption"}
    return [s.name for s in all_specs()
            if not s.needs & DEFAULT_EXCLUDE_NEEDS and (s.needs & RESOURCE_NEEDS) <= have and s.input_kind in kinds]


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
    from frame_retrieval.methods.registry import get_method, get_spec

    cfg = config or BenchConfig()
    note = on_method or (lambda m, s: logger.info("%s: %s", m, s))
    run = _Run.open(protocol_dir, Path(out), cfg, fold)
    names = list(methods) if methods else default_methods(run.train.resources, run.text_only())
    for n in names:
        get_spec(n)  # fail early, with the did-you-mean message, on an unknown name
    todo = run.todo(names)
    produced: list[ResultFile] = []
    for name in names:
        splits = [s for s in cfg.splits if (name, s) in todo]
        if not splits:
            note(name, "up to date (only-missing mode)")
            continue
        spec = get_spec(name)
        method = get_method(name, **cfg.method_kwargs.get(name, {}))  # its needs may follow its arguments
        probe_scene = run.scene(run.protocol.splits[splits[0]][0])
        unmet = unmet_needs(method, probe_scene, set(run.train.resources) | {"probes"})
        if unmet:
            reason = unmet_reason(unmet)
            note(name, f"skipped: {reason}")
            produced += [run.save(spec, split, [], skipped=reason) for split in splits]
            continue
        note(name, "fit")
        t0 = time.perf_counter()
        method.fit(run.train)
        fit_s = time.perf_counter() - t0
        for split in splits:
            t1 = time.perf_counter()
            rows = run.rank_split(method, name, split)
            extra: dict[str, Any] = {"fit_seconds": round(fit_s, 3), "eval_seconds": round(time.perf_counter() - t1, 3)}
            probes = getattr(method, "probes_", None)
            if probes is not None:  # FRAME variants: which probes produced these rankings
                extra["probes_hash"] = probes.hash
                extra["probe_attributes"] = len(probes.attributes)
            produced.append(run.save(spec, split, rows, extra=extra))
            note(name, f"{split}: {len(rows)} query-scene pairs")
    return produced


@dataclass
class _Run:
    """One harness run over one protocol: its memory, training data, result hashes and loaded scenes."""

    protocol: Any
    store: Any
    out: Path
    cfg: BenchConfig
    fold: int | None
    train: TrainingData
    base_hashes: dict[str, str | None]
    scenes: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def open(cls, protocol_dir: str | Path, out: Path, cfg: BenchConfig, fold: int | None) -> _Run:
        """Load the protocol and its memory, build the shared resources and the training data (once)."""
        from frame_retrieval.memory.db import open_reader
        from frame_retrieval.protocol import Protocol

        protocol = Protocol.load(protocol_dir)
        if protocol.memory_root is None:
            raise ValueError(
                f"The protocol in {protocol_dir} records no memory root; rebuild it with `frame protocol build`."
            )
        store = open_reader(protocol.memory_root)
        out.mkdir(parents=True, exist_ok=True)
        resources = build_resources(protocol, store, cfg, out / "probes")
        seen = tuple(protocol.seen_compositions)
        train = TrainingData(
            protocol=protocol,
            store=store,
            train_pool=[(s, o) for s, ids in protocol.train_pool.items() for o in ids],
            seen_compositions=seen,
            query_forms={c: tuple(q.text for q in protocol.queries_for(c)) for c in seen},
            seed=cfg.seed,
            config=cfg.fit_settings(),
            resources=resources,
        )
        base_hashes = {"memory": store.content_hash(), "protocol": str(protocol.meta.get("hash", "")) or None}
        return cls(protocol, store, out, cfg, fold, train, base_hashes)

    def scene(self, sid: str) -> Any:
        """Scene ``sid``, loaded once per run (every method ranks the same objects)."""
        if sid not in self.scenes:
            self.scenes[sid] = self.store.load(sid)
        return self.scenes[sid]

    def text_only(self) -> bool:
        """Whether the memory holds no visual embeddings (judged on its first scene)."""
        ids = self.store.scene_ids()
        return bool(ids) and "visual" not in self.scene(ids[0]).arrays

    def hashes_of(self, method: str) -> dict[str, str | None]:
        """The hashes a result of ``method`` records (memory, protocol, and the run's config for it)."""
        fit_cfg = {k: v for k, v in self.train.config.record().items() if k != "progress"}
        kw = dict(self.cfg.method_kwargs.get(method, {}))
        return {**self.base_hashes, "config": config_hash({"fit": fit_cfg, "kwargs": kw, "seed": self.cfg.seed,
                                                           "text_encoder": self.train.resources.text_encoder.name,
                                                           "max_scenes": self.cfg.max_scenes})}

    def todo(self, names: Sequence[str]) -> set[tuple[str, str]]:
        """(method, split) pairs to (re)compute: all, or in only-missing mode those without an up-to-date result."""
        if not self.cfg.only_missing:
            return {(n, s) for n in names for s in self.cfg.splits}
        return {(m.method, m.split) for m in missing(names, self.cfg.splits, self.out, self.hashes_of,
                                                     folds=(self.fold,))}

    def rank_split(self, method: Any, name: str, split: str) -> list[Any]:
        """One result row per (query, scene) pair of ``split``: the ranks of the targets and the times."""
        protocol = self.protocol
        pairs = protocol.pairs(split)
        if self.cfg.max_scenes is not None:
            keep = set(protocol.splits[split][: self.cfg.max_scenes])
            pairs = [p for p in pairs if p.scene_id in keep]
        rows = []
        with _ranking_progress(sum(p.n_pairs for p in pairs), self.cfg.progress, f"{name} [{split}]") as bar:
            for pair in pairs:
                sc = self.scene(pair.scene_id)
                drop = set(pair.unknown)
                for qid in pair.query_ids:
                    text = protocol.query(qid).text
                    rr = method.rank(sc, text, pair.composition)
                    ranked = [o for o in rr.object_ids if o not in drop] if drop else rr.object_ids
                    rows.append(make_row(pair.scene_id, pair.composition, pair.cls, qid, ranked,
                                         pair.targets, rr.decompose_ms, rr.score_ms, query=text))
                    bar.update(1)
        return rows

    def save(self, spec: MethodSpec, split: str, rows: list[Any], skipped: str | None = None,
             extra: dict[str, Any] | None = None) -> ResultFile:
        """Write the result file of ``spec``'s method on ``split`` (a skipped one has no rows and its reason)."""
        name = spec.name
        meta = ResultMeta(
            method=name,
            split=split,
            hashes=self.hashes_of(name),
            config={"fit": self.train.config.record(), "kwargs": dict(self.cfg.method_kwargs.get(name, {})),
                    "seed": self.cfg.seed},
            synthetic=bool(self.protocol.synthetic),
            group=spec.group,
            paper_name=spec.paper_name,
            machine=machine_info(),
            fold=self.fold,
            skipped=skipped,
            extra=dict(extra or {}),
        )
        res = ResultFile(meta=meta, rows=rows)
        save_result(res, self.out)
        return res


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

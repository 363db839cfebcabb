"""Figures over several runs (seeds or folds) and the near-miss analysis of wrong answers (issues 8 and 13).

Both read only result files (and, for near-misses, the protocol each run was evaluated on); nothing is rerun.

* :func:`spread_table`: every method's main-table figures and per-class P@1 as the mean ± sample standard
  deviation over *units*: each result file of a method is one unit (one seed's ``<method>/test.json``, or one
  fold's ``<method>/test.fold<k>.json``), so three seed folders give mean ± std over seeds and one k-fold folder
  gives mean ± std over folds.
* :func:`near_miss_table`: for each method, class and unit, the wrong top-1 answers (pairs whose first-ranked
  object is not a target) and how many of them are near-misses of the pair (all but one required attribute a known
  positive, the remaining one a known negative: ``Pair.near_misses``), with the family of the attribute that the
  winning near-miss lacks. C1 has no near-misses by definition.

``scripts/seed_report.py`` renders both as Markdown (the tables of docs/benchmarks.md).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Collection, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.bench.report import _split_tables
from frame_retrieval.bench.results import ResultFile, load_results


def _files(dirs: Sequence[str | Path], split: str, compositions: Collection[str] | None,
           methods: Collection[str] | None) -> dict[str, list[tuple[Path, ResultFile]]]:
    by: dict[str, list[tuple[Path, ResultFile]]] = defaultdict(list)
    keep = set(compositions) if compositions is not None else None
    for d in dirs:
        for f in load_results(d):
            if f.meta.split != split or f.meta.skipped or (methods is not None and f.meta.method not in methods):
                continue
            if keep is not None:
                f = replace(f, rows=[r for r in f.rows if r.composition in keep])
            if f.rows:
                by[f.meta.method].append((Path(d), f))
    return by


def spread_table(dirs: Sequence[str | Path], split: str = "test", compositions: Collection[str] | None = None,
                 methods: Collection[str] | None = None) -> dict[str, Any]:
    """Mean ± sample std (ddof 1) over the result files of each method in ``dirs``.

    Args:
        dirs: results folders (one per seed, or one k-fold folder).
        split: the split to read.
        compositions: only rows of these compositions (the headline compositions of a k-fold run).
        methods: only these methods (default: every method with rows).

    Returns:
        ``{"methods": {m: {"P@1", "Hit@5", "MRR", "mAP", "latency_ms", ..., "std": {...}, "n_folds"}},
        "per_class": {m: {"C1": .., "std": {...}}}, "units": {m: [(dir, seed, fold), ...]},
        "seeds": sorted seeds, "synthetic": bool}`` (``n_folds`` counts units, as in the k-fold report).
    """
    by = _files(dirs, split, compositions, methods)
    if not by:
        raise ValueError(f"No {split!r} results with rows under {', '.join(map(str, dirs))}.")
    figures, per_class = _split_tables({m: [f for _, f in fs] for m, fs in by.items()})
    units = {m: [(str(d), f.meta.config.get("seed"), f.meta.fold) for d, f in fs] for m, fs in by.items()}
    seeds = sorted({u[1] for us in units.values() for u in us if u[1] is not None})
    synthetic = any(f.meta.synthetic for fs in by.values() for _, f in fs)
    return {"methods": figures, "per_class": per_class, "units": units, "seeds": seeds, "synthetic": synthetic}


def _protocol_for(result_dir: Path, protocol: str | Path, fold: int | None) -> Any:
    from frame_retrieval.protocol.kfold import KFoldProtocol, is_kfold_protocol
    from frame_retrieval.protocol.model import Protocol

    if is_kfold_protocol(protocol):
        if fold is None:
            raise ValueError(f"{protocol} is a k-fold protocol but the results in {result_dir} record no fold.")
        return KFoldProtocol.load(protocol).fold(fold)
    return Protocol.load(protocol)


def near_miss_table(runs: Sequence[tuple[str | Path, str | Path]], methods: Sequence[str], split: str = "test",
                    compositions: Collection[str] | None = None) -> dict[str, Any]:
    """Which wrong top-1 answers are near-misses, per method and class.

    Args:
        runs: ``(results folder, protocol folder)`` pairs; a k-fold protocol folder serves every fold of its results.
        methods: the methods to analyse.
        split: the split to read.
        compositions: only rows of these compositions.

    Returns:
        ``{m: {"per_class": {cls: {"wrong": n, "near_miss": n, "fraction": mean over units, "std": sample std over
        units or None, "pooled": near_miss / wrong}}, "missing_family": {family: n}}}``; ``missing_family`` counts,
        over the near-miss wrong answers, the family (category, size, material, ...) of the required attribute the
        near-miss lacks.
    """
    from frame_retrieval.memory.db import open_reader
    from frame_retrieval.vocab import COMPOSITION_BY_NAME, FAMILY_OF

    out: dict[str, Any] = {}
    label_cache: dict[tuple[str, str], dict[str, dict[str, bool]]] = {}
    for m in methods:
        counts: dict[str, list[tuple[int, int]]] = defaultdict(list)  # cls -> per unit (wrong, near)
        fam: Counter[str] = Counter()
        for d, proto_dir in runs:
            for f in load_results(d):
                if f.meta.method != m or f.meta.split != split or f.meta.skipped or not f.rows:
                    continue
                proto = _protocol_for(Path(d), proto_dir, f.meta.fold)
                store = open_reader(proto.memory_root)
                pairs = {(p.scene_id, p.composition): p for p in proto.pairs(split)}
                unit: dict[str, list[int]] = defaultdict(lambda: [0, 0])
                for r in f.rows:
                    if compositions is not None and r.composition not in compositions:
                        continue
                    tally = unit[r.cls]
                    if r.target_ranks and r.target_ranks[0] == 1:
                        continue
                    tally[0] += 1
                    pair = pairs[(r.scene_id, r.composition)]
                    top = r.top_ids[0] if r.top_ids else None
                    if top is None or top not in pair.near_misses:
                        continue
                    tally[1] += 1
                    key = (str(proto.memory_root), r.scene_id)
                    if key not in label_cache:
                        scene = store.load(r.scene_id)
                        label_cache[key] = {o.object_id: dict(o.labels) for o in scene.objects}
                    labels = label_cache[key][top]
                    for a in COMPOSITION_BY_NAME[r.composition].attributes:
                        if labels.get(a) is False:
                            fam[FAMILY_OF[a]] += 1
                for cls, (w, n) in unit.items():
                    counts[cls].append((w, n))
        per_class: dict[str, Any] = {}
        for cls in sorted(counts):
            units = counts[cls]
            wrong = sum(w for w, _ in units)
            near = sum(n for _, n in units)
            fr = [100.0 * n / w for w, n in units if w > 0]
            per_class[cls] = {
                "wrong": wrong,
                "near_miss": near,
                "fraction": float(np.mean(fr)) if fr else None,
                "std": float(np.std(fr, ddof=1)) if len(fr) > 1 else None,
                "pooled": 100.0 * near / wrong if wrong else None,
            }
        out[m] = {"per_class": per_class, "missing_family": dict(fam.most_common())}
    return out


__all__ = ["near_miss_table", "spread_table"]

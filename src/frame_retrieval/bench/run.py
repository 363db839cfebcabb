"""``frame bench`` as one library call: resolve the protocol, run every method, render the report.

The one path of a run (docs/architecture.md draws it):

1. :func:`frame_retrieval.bench.inputs.resolve_protocol`: the world and protocol (built or reused);
2. :func:`frame_retrieval.bench.harness.run_bench` (or, on a k-fold protocol,
   :func:`frame_retrieval.bench.kfold.run_kfold_bench`, which calls it once per fold): fit each method, rank every
   query-scene pair, write ``<method>/<split>.json``;
3. :func:`frame_retrieval.bench.report.render_report` (per fold set: ``render_kfold_report``): the report from the
   result files only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from frame_retrieval.bench.harness import BenchConfig


@dataclass(frozen=True)
class BenchRun:
    """What :func:`bench` produced.

    Attributes:
        protocol: the protocol folder evaluated.
        results: the results folder (result files, ``report.md``, ``report.json``, plots).
        report: the rendered report (``render_report``'s dict, or the k-fold report).
        kfold: whether the protocol was a k-fold protocol.
    """

    protocol: Path
    results: Path
    report: dict[str, Any]
    kfold: bool


def bench(
    protocol: Path,
    results: Path,
    config: BenchConfig,
    methods: Sequence[str] | None = None,
    on_method: Callable[[str, str], None] | None = None,
) -> BenchRun:
    """Run ``methods`` (None: the defaults) on ``protocol`` into ``results`` and render the report.

    The main table's split is ``test`` unless only ``val`` was evaluated. Probe validation reports written
    during the run (``results/probes/*/report.json``) go into the report.
    """
    from frame_retrieval.bench.harness import probe_reports_in, run_bench
    from frame_retrieval.bench.report import render_report
    from frame_retrieval.protocol.kfold import is_kfold_protocol

    if is_kfold_protocol(protocol):  # issue 5: one run per fold, one report (mean ± std over folds)
        from frame_retrieval.bench.kfold import run_kfold_bench

        krep = run_kfold_bench(protocol, methods, results, config, on_method=on_method)
        return BenchRun(protocol, results, krep, kfold=True)
    run_bench(protocol, methods, results, config, on_method=on_method)
    main_split = "test" if "test" in config.splits else config.splits[0]
    rep = render_report(results, probe_reports=probe_reports_in(results) or None, split=main_split)
    return BenchRun(protocol, results, rep, kfold=False)


__all__ = ["BenchRun", "bench"]

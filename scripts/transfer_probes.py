"""Transfer of world-trained caption probes to real captions (issue 12, point 2).

Runs, on every fold of a k-fold protocol of a captioned real memory (hssd-mini), FRAME-T with *fixed* probes
trained elsewhere (the embedded world's captions) beside the usual methods (``frame-t`` trained on the fold,
``zs-caption``), through the ordinary harness, so the tables are the k-fold report's (headline and material).

    python scripts/transfer_probes.py --kfold runs/hssd-mini/kfold --probes world-small=PROBES_DIR \
        --probes world-full=PROBES_DIR2 --out runs/transfer [--methods frame-t,zs-caption]

Each ``--probes NAME=DIR`` becomes a method ``frame-t-NAME`` (probes loaded, never trained; lexicon decomposer).
The combined report is ``OUT/tables/headline/report.md`` (and ``material``), as for ``frame bench``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from frame_retrieval.methods.base import TrainingData
from frame_retrieval.methods.frame import FrameRetriever, probe_needs
from frame_retrieval.methods.registry import ATTRIBUTE_COMPOSITIONAL, register


class FixedProbesFrame(FrameRetriever):
    """FRAME-T whose probes are loaded from a folder instead of trained on the fold."""

    def __init__(self, probes_dir: str = "", name: str = "frame-t-fixed", **_: Any) -> None:
        super().__init__(input_kind="t", decomposer="lexicon", name=name)
        self.probes_dir = probes_dir

    def fit(self, train: TrainingData) -> FixedProbesFrame:
        from frame_retrieval.probes import ProbeSet
        from frame_retrieval.queries import get_decomposer

        self.probes_ = ProbeSet.load(self.probes_dir)
        shared = train.resources.decomposer
        self.decomposer_ = shared if shared is not None and getattr(shared, "name", "") == "lexicon" else \
            get_decomposer("lexicon")
        self.columns_ = list(self.probes_.attributes)
        self._scene_cache = {}
        return self


def main(argv: list[str] | None = None) -> int:
    from frame_retrieval.bench.harness import BenchConfig
    from frame_retrieval.bench.kfold import run_kfold_bench

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kfold", required=True, help="k-fold protocol folder (frame protocol build --folds K)")
    ap.add_argument("--probes", action="append", default=[], help="NAME=DIR of fixed 't' probes (repeatable)")
    ap.add_argument("--methods", default="frame-t,zs-caption", help="other methods to run beside (comma-separated)")
    ap.add_argument("--out", required=True, help="results folder")
    args = ap.parse_args(argv)
    names: list[str] = []
    kwargs: dict[str, dict[str, Any]] = {}
    for spec in args.probes:
        tag, _, d = spec.partition("=")
        name = f"frame-t-{tag}"
        register(name, lambda _n=name, **kw: FixedProbesFrame(name=_n, **kw), group=ATTRIBUTE_COMPOSITIONAL,
                 paper_name=name, description=f"FRAME-T with fixed probes from {d}", needs=probe_needs("t"),
                 input_kind="text-only", replace=True)
        kwargs[name] = {"probes_dir": str(Path(d).resolve())}
        names.append(name)
    names += [m for m in args.methods.split(",") if m]
    cfg = BenchConfig(method_kwargs=kwargs, progress=False)
    report = run_kfold_bench(args.kfold, names, args.out, cfg, make_plots=False)
    head = report.get("methods", {})
    print(json.dumps({m: {k: v for k, v in fig.items() if k in ("p@1", "hit@5", "mrr", "map")}
                      for m, fig in head.items()}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

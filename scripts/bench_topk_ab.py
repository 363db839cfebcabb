"""Top-5 over a 1M-object column-major score cache: this checkout, an older ``retrieval.py`` and the one-pass floor,
alternating in one process so that load hits all three alike.

    git show 3a7b779:src/frame_retrieval/retrieval.py > /tmp/retrieval_old.py
    python scripts/bench_topk_ab.py --old /tmp/retrieval_old.py --runs 151

Prints the fastest run, the 10th percentile and the median of each in ms, and each one's ratio to the floor (one
sum per column the query reads). The answers of the two versions are checked equal first. Not a test: the figures
depend on the machine and its load; on a loaded machine compare the fastest runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from frame_retrieval import retrieval
from frame_retrieval.queries import get_decomposer
from frame_retrieval.vocab import ATTRIBUTES


def _load(path: str) -> Any:
    spec = importlib.util.spec_from_file_location("retrieval_old", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["retrieval_old"] = mod
    spec.loader.exec_module(mod)
    return mod


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", help="an older frame_retrieval/retrieval.py to compare with")
    ap.add_argument("--objects", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=151)
    ap.add_argument("--query", default="a wooden chair with a soft seat, not metal")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    F = np.asfortranarray(rng.random((args.objects, len(ATTRIBUTES)), dtype=np.float32))
    cols, ids = list(ATTRIBUTES), [f"o{i}" for i in range(args.objects)]
    dec = get_decomposer("lexicon").decompose(args.query)
    w, e, _ = retrieval.usable_terms(cols, dec)
    used = [cols.index(a) for a in dict.fromkeys([*w, *e])]
    fns: dict[str, Callable[[], Any]] = {
        "floor": lambda: [F[:, j].sum() for j in used],
        "top-5 now": lambda: retrieval.answer_from_scores(F, cols, ids, dec, top_k=5),
    }
    if args.old:
        old = _load(args.old)
        got = retrieval.answer_from_scores(F, cols, ids, dec, top_k=5).ranked
        ref = old.answer_from_scores(F, cols, ids, dec, top_k=5).ranked
        assert [(r.object_id, r.score) for r in got] == [(r.object_id, r.score) for r in ref], "answers differ"
        fns["top-5 old"] = lambda: old.answer_from_scores(F, cols, ids, dec, top_k=5)
    times: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():
        f()  # warm-up
    for _ in range(args.runs):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(1e3 * (time.perf_counter() - t0))
    base = {s: fn(times["floor"]) for s, fn in (("min", min), ("p10", lambda v: float(np.percentile(v, 10))),
                                               ("median", statistics.median))}
    print(f"{args.objects:,} objects column-major, query {args.query!r}, {len(used)} columns, {args.runs} runs each")
    print("| | fastest | 10th percentile | median |\n|---|---:|---:|---:|")
    for k, v in times.items():
        cells = [(min(v), base["min"]), (float(np.percentile(v, 10)), base["p10"]), (statistics.median(v), base["median"])]
        print(f"| {k} | " + " | ".join(f"{x:.2f} ms ({x / b:.1f}x)" for x, b in cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

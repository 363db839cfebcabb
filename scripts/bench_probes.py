"""Measure batched probe training against independent per-attribute training (same data, same seeds).

Prints the max |score difference| between the two paths and the speed-up of the batched model.

    python scripts/bench_probes.py                      # synthetic problem: n=3000, d=256, 47 attributes, 5 epochs
    python scripts/bench_probes.py --n 12000 --d 1152 --epochs 2 --attributes 47
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from frame_retrieval.probes.config import ProbeConfig
from frame_retrieval.probes.train import train_probe_single, train_probes
from frame_retrieval.vocab import ATTRIBUTES, N_ATTRIBUTES


def synthetic_problem(n: int, d: int, n_attr: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random inputs ``[n, d]`` and labels ``[n, 47]`` from random linear rules (first ``n_attr`` attributes)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d)).astype(np.float32)
    Y = np.zeros((n, N_ATTRIBUTES), np.int8)
    W = rng.normal(size=(d, n_attr))
    logits = X @ W / np.sqrt(d) + rng.normal(size=(n, n_attr)) * 0.5
    rates = rng.uniform(0.03, 0.3, size=n_attr)
    thr = np.array([np.quantile(logits[:, j], 1 - rates[j]) for j in range(n_attr)])
    Y[:, :n_attr] = logits > thr
    Y[rng.random((n, N_ATTRIBUTES)) < 0.05] = -1  # a few unknown labels
    return X, Y


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--d", type=int, default=256)
    ap.add_argument("--attributes", type=int, default=47)
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--dtype", default="float32", choices=["float32", "float64"], help="float64 isolates rounding effects"
    )
    args = ap.parse_args()
    X, Y = synthetic_problem(args.n, args.d, args.attributes, args.seed)
    cfg = ProbeConfig(epochs=args.epochs, seed=args.seed)
    t0 = time.perf_counter()
    batched = train_probes(X, Y, cfg, dtype=args.dtype)
    t_batched = time.perf_counter() - t0
    S = batched.predict(X)
    t_single = 0.0
    diffs = []
    for j, a in enumerate(batched.attributes):
        t0 = time.perf_counter()
        single = train_probe_single(X, Y[:, ATTRIBUTES.index(a)], a, cfg, dtype=args.dtype)
        t_single += time.perf_counter() - t0
        diffs.append(np.abs(single.predict(X)[:, 0] - S[:, j]))
    diff = np.concatenate(diffs)
    print(
        f"problem: n={args.n} d={args.d} attributes={len(batched.attributes)} epochs={args.epochs} "
        f"dtype={args.dtype} (synthetic)"
    )
    print(f"batched training:      {t_batched:8.2f} s")
    print(f"independent training:  {t_single:8.2f} s  ({len(batched.attributes)} loops)")
    print(f"speed-up:              {t_single / t_batched:8.2f} x")
    print(f"|score difference|: max {diff.max():.3g}, p99 {np.percentile(diff, 99):.3g}, median {np.median(diff):.3g}")


if __name__ == "__main__":
    main()

"""Per-query cost of every scoring rule on a cached score matrix (issue 13): scoring + stable sort, no decomposition.

    python scripts/bench_rules.py                       # [120, 46] random cache, built-in query phrases
    python scripts/bench_rules.py --protocol $FRAME_HOME/protocols/full-seed0   # the protocol's 600 query forms

The decompositions are made once up front (lexicon), so the figures are the rule alone: the score vector from the
cached matrix ``S`` ``[n_objects, n_attrs]`` (with the Platt maps for the calibrated rules, on the query's columns)
and the ranking. Prints p50 / p99 in microseconds per rule.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from frame_retrieval.queries import get_decomposer
from frame_retrieval.retrieval import rank, score_objects, usable_terms
from frame_retrieval.rules import RULES, PlattCalibration, score_with_rule
from frame_retrieval.vocab import ATTRIBUTES

PHRASES = (
    "a wooden table", "a large metal cabinet", "a small fabric chair", "a wooden table, preferably not metal",
    "something soft to sit on", "a tall lamp that is not metal", "a large wooden bed", "a leather couch",
    "a small glass table", "a plant in a pot",
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", type=int, default=120)
    ap.add_argument("--protocol", help="use this protocol's query forms")
    ap.add_argument("--repeat", type=int, default=2000, help="queries timed per rule")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    columns = [a for a in ATTRIBUTES if a != ATTRIBUTES[-1]]  # 46 probes, as the full world's vis probe set
    S = rng.random((args.objects, len(columns))).astype(np.float32)
    cal = PlattCalibration(params={a: (float(rng.uniform(0.5, 2)), float(rng.normal())) for a in columns})
    if args.protocol:
        from frame_retrieval.protocol import Protocol

        texts = [q.text for forms in Protocol.load(args.protocol).queries.values() for q in forms]
    else:
        texts = list(PHRASES)
    dec = get_decomposer("lexicon")
    decs = [d for d in (dec.decompose(t) for t in texts) if any(usable_terms(columns, d)[:2])]
    print(f"S [{args.objects}, {len(columns)}], {len(decs)} distinct decompositions, {args.repeat} queries per rule")
    for name in ("paper (retrieval.score_objects)", *RULES):
        times = np.empty(args.repeat)
        for i in range(args.repeat):
            d = decs[i % len(decs)]
            t0 = time.perf_counter()
            s = score_objects(S, columns, d) if name.startswith("paper") else score_with_rule(S, columns, d, name, cal)
            rank(s)
            times[i] = time.perf_counter() - t0
        print(f"{name:<32} p50 {np.percentile(times, 50) * 1e6:7.1f} us   p99 {np.percentile(times, 99) * 1e6:7.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

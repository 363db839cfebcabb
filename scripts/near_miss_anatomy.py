"""Why the near-misses that win under the paper's rule win (issue 13; docs/benchmarks.md §5.5).

    python scripts/near_miss_anatomy.py --protocol $FRAME_HOME/protocols/full-seed0 \\
        --probes runs/seed0/probes/vis-<key> [--split test]

Recomputes the paper rule's ranking of every C2-C6 query-scene pair from the stored probes and the lexicon (the
protocol's unknown objects left out, as the harness does) and, for each wrong top-1 answer that is a near-miss,
looks at the attribute the near-miss lacks: is it in the decomposition at all, does its probe say yes (>= 0.5) to
the near-miss, is it higher there than on the best-ranked target, and is the near-miss's weakest term stronger than
the target's. Prints the counts.
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.probes import ProbeSet, ensure_cache
from frame_retrieval.protocol import Protocol
from frame_retrieval.queries import get_decomposer
from frame_retrieval.retrieval import score_objects
from frame_retrieval.rules import evidence_terms
from frame_retrieval.vocab import COMPOSITION_BY_NAME


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--protocol", required=True)
    ap.add_argument("--probes", required=True, help="the vis (or vt, t) probe folder the run trained")
    ap.add_argument("--split", default="test")
    args = ap.parse_args()
    proto = Protocol.load(args.protocol)
    store = MemoryStore.open(proto.memory_root)
    probes = ProbeSet.load(args.probes)
    cols = list(probes.attributes)
    dec = get_decomposer("lexicon")
    st: Counter[str] = Counter()
    gaps = []
    for pair in proto.pairs(args.split):
        if pair.cls == "C1":
            continue
        sc = store.load(pair.scene_id)
        S = ensure_cache(sc, probes)
        ids = sc.object_ids
        unk, tg, nm = set(pair.unknown), set(pair.targets), set(pair.near_misses)
        labels_of = {o.object_id: o.labels for o in sc.objects}
        for qid in pair.query_ids:
            d = dec.decompose(proto.query(qid).text)
            try:
                X, _, terms = evidence_terms(S, cols, d)
            except ValueError:
                continue
            s = score_objects(S, cols, d)
            s[[i for i, o in enumerate(ids) if o in unk]] = -np.inf
            order = np.lexsort((np.arange(len(s)), -s))
            top = int(order[0])
            if ids[top] in tg:
                continue
            st["wrong top-1"] += 1
            if ids[top] not in nm:
                continue
            st["near-miss wins"] += 1
            lacking = next(a for a in COMPOSITION_BY_NAME[pair.composition].attributes
                           if labels_of[ids[top]].get(a) is False)
            if lacking not in terms:
                st["lacking attribute not in the decomposition"] += 1
                continue
            j = terms.index(lacking)
            best = next(int(i) for i in order if ids[i] in tg)
            st["probe says yes (>= 0.5) on the lacking attribute"] += int(X[top, j] >= 0.5)
            st["near-miss above the best target on the lacking attribute"] += int(X[top, j] > X[best, j])
            st["near-miss's weakest term stronger than the target's"] += int(X[top].min() > X[best].min())
            gaps.append((X[top, j], X[best, j]))
    for k, v in st.items():
        print(f"{k}: {v}")
    if gaps:
        g = np.array(gaps).mean(axis=0)
        print(f"mean evidence on the lacking attribute: near-miss {g[0]:.3f}, best target {g[1]:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

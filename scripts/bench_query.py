"""Query-path benchmark: per-query latency (lexicon decomposition + cached scoring + sort), ingestion throughput,
probe training time.

    python scripts/bench_query.py                       # synthetic 120-object scene, random probes, 2000 queries
    python scripts/bench_query.py --train-epochs 2      # also time probe training on a full-world-sized random problem
    python scripts/bench_query.py --protocol DIR        # queries = the protocol's frozen query forms
    python scripts/bench_query.py --probes DIR          # trained probes (e.g. runs/bench-full/probes/vis-*): also
                                                        # prints their measured training time from report.json

The scene and probes are random (latency does not depend on the weights' values); the probe shapes are the paper's
(47 attributes, d -> 256 -> 128 -> 1). Training time is measured on a random problem of the full world's size
(n training objects, d=1152) for ``--train-epochs`` epochs and extrapolated linearly to 80 epochs; say so when you
quote it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.probes.cache import compute_cache, ensure_cache
from frame_retrieval.probes.model import ProbeSet
from frame_retrieval.retrieval import answer_from_scores, rank, score_objects
from frame_retrieval.vocab import ATTRIBUTES, COMPOSITIONS

_TEMPLATES = ("{}", "the {}", "find the {}", "{}, ideally", "a {} please")


def random_probes(d: int, seed: int = 0) -> ProbeSet:
    """47 probes with the paper's layer sizes and random weights."""
    rng = np.random.default_rng(seed)
    k = len(ATTRIBUTES)
    p = {
        "W1": rng.normal(size=(k, d, 256)).astype(np.float32) / np.sqrt(d),
        "b1": np.zeros((k, 256), np.float32),
        "W2": rng.normal(size=(k, 256, 128)).astype(np.float32) / 16,
        "b2": np.zeros((k, 128), np.float32),
        "W3": rng.normal(size=(k, 128, 1)).astype(np.float32) / 11,
        "b3": np.zeros((k, 1), np.float32),
    }
    return ProbeSet(attributes=list(ATTRIBUTES), input_kind="vis", params=p)


def random_scene(n: int, d: int, seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    objs = [ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category="x") for i in range(n)]
    return Scene(scene_id="bench", objects=objs, arrays={"visual": rng.normal(size=(n, d)).astype(np.float32)})


def query_texts(n: int, protocol: str | None) -> list[str]:
    if protocol:
        from frame_retrieval.protocol.model import Protocol

        p = Protocol.load(protocol)
        base = [q.text for forms in p.queries.values() for q in forms]
    else:
        base = [t.format(c.name.replace("_", " ")) for t in _TEMPLATES for c in COMPOSITIONS]
    return [base[i % len(base)] for i in range(n)]


def pct(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x) * 1e3, q))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", type=int, default=120)
    ap.add_argument("--d", type=int, default=1152)
    ap.add_argument("--queries", type=int, default=2000)
    ap.add_argument("--protocol", default=None)
    ap.add_argument("--train-epochs", type=int, default=0, help="time probe training for this many epochs (0: skip)")
    ap.add_argument("--train-n", type=int, default=12000, help="training objects of the random training problem")
    ap.add_argument("--probes", default=None, help="use these trained probes instead of random ones")
    args = ap.parse_args()

    from frame_retrieval.queries.factory import get_decomposer

    dec = get_decomposer("lexicon")
    report = None
    if args.probes:
        probes = ProbeSet.load(args.probes)
        report = ProbeSet.load_report(args.probes)
        args.d = probes.input_dim
    else:
        probes = random_probes(args.d)
    scene = random_scene(args.objects, args.d)
    S = ensure_cache(scene, probes)
    cols = probes.attributes
    ids = scene.object_ids
    texts = query_texts(args.queries, args.protocol)
    for t in texts[:50]:  # warm-up
        answer_from_scores(S, cols, ids, dec.decompose(t), top_k=5)

    usable = set(cols)
    t_dec, t_score, t_sort, t_answer, t_e2e = [], [], [], [], []
    empty = 0
    for t in texts:
        t0 = time.perf_counter()
        d = dec.decompose(t)
        t1 = time.perf_counter()
        if not any(a in usable for a in (*d.weights, *d.exclusions)):  # nothing to score with these probes
            empty += 1
            continue
        sc = score_objects(S, cols, d)
        t2 = time.perf_counter()
        rank(sc)
        t3 = time.perf_counter()
        answer_from_scores(S, cols, ids, d, top_k=5)
        t4 = time.perf_counter()
        t_dec.append(t1 - t0)
        t_score.append(t2 - t1)
        t_sort.append(t3 - t2)
        t_answer.append(t4 - t3)
    for t in texts:  # end to end, as a user calls it: decompose + answer (score, sort, evidence for top 5)
        t0 = time.perf_counter()
        answer_from_scores(S, cols, ids, dec.decompose(t), top_k=5)
        t_e2e.append(time.perf_counter() - t0)

    print(f"query latency over {len(texts)} queries, {args.objects}-object scene, cached scores [{args.objects}, {probes.n_attributes}]")
    print(f"  ({empty} queries had no recognised attribute with a probe and were not timed part by part)")
    print(f"  {'part':<34} {'p50 ms':>8} {'p99 ms':>8}")
    for name, xs in (
        ("lexicon decomposition", t_dec),
        ("cached scoring (weighted mean)", t_score),
        ("sort (stable, ties by row)", t_sort),
        ("answer (score+sort+top-5 evidence)", t_answer),
        ("end to end (decompose + answer)", t_e2e),
    ):
        print(f"  {name:<34} {pct(xs, 50):8.4f} {pct(xs, 99):8.4f}")

    # ingestion: eager cache of every probe for a scene
    reps = max(3, 20000 // args.objects)
    t0 = time.perf_counter()
    for _ in range(reps):
        compute_cache(scene, probes)
    dt = time.perf_counter() - t0
    big = random_scene(5000, args.d, seed=1)
    t0 = time.perf_counter()
    compute_cache(big, probes)
    dt_big = time.perf_counter() - t0
    print(
        f"ingestion ({probes.n_attributes} probes, d={args.d}): {reps * args.objects / dt:,.0f} objects/s in {args.objects}-object scenes; "
        f"{5000 / dt_big:,.0f} objects/s in one 5000-object batch"
    )

    if report is not None and "train_seconds" in report:
        print(
            f"probe training (measured when {args.probes} was trained: {report.get('n_train_objects')} training "
            f"objects, {probes.n_attributes} attributes, d={probes.input_dim}): {report['train_seconds']:.1f} s"
        )
    if args.train_epochs > 0:
        import sys

        sys.path.insert(0, "scripts")
        from bench_probes import synthetic_problem

        from frame_retrieval.probes.config import ProbeConfig
        from frame_retrieval.probes.train import train_probes

        X, Y = synthetic_problem(args.train_n, args.d, 47, 0)
        t0 = time.perf_counter()
        train_probes(X, Y, ProbeConfig(epochs=args.train_epochs))
        dt = time.perf_counter() - t0
        print(
            f"probe training (random problem of the full world's size: n={args.train_n}, d={args.d}, 47 attributes): "
            f"{dt:.1f} s for {args.train_epochs} epochs -> about {dt / args.train_epochs * 80 / 60:.1f} min for 80 epochs"
        )


if __name__ == "__main__":
    main()

"""Scale benchmark of the query path and the database store: 1k to 1M objects, in one run.

    python scripts/bench_scale.py                                   # 1k, 10k, 100k, 1M objects
    python scripts/bench_scale.py --sizes 1000,100000 --repeat 9
    python scripts/bench_scale.py --pg postgresql://root@127.0.0.1:5432/test --db-max 100000

Per size it prints, measured in this process (median of ``--repeat`` runs after one warm-up;
``--stat min`` gives the fastest run instead, the figure to compare on a loaded machine):

- **in-process top-5**: ``answer_from_scores(S, ..., top_k=5)`` on an ``[n, 47]`` float32 score matrix held
  row-major (as a store loads it) and column-major (a copy made once, as an in-process reader can keep it): from
  50,000 objects on, a float32 bound computed block by block and the exact float64 FRAME score for the few rows
  near the 5th (``retrieval._blocked_top_k``); beside it the **floor**: one pass over the columns the query reads (a
  sum of each) in that same layout; the same answer without the blocked pass (every object scored in float64, then
  :func:`rank`'s partial selection); and the old path (score, then a full ``lexsort``). The answers are checked
  equal (rows and float64 scores) before timing.
- **cross-scene search** over a memory of ``n / --per-scene`` scenes on SQLite and PostgreSQL: the stored score
  caches read in one snapshot (``DbStore.read_scores``) and ranked in-process (``frame_retrieval.search``), and the
  part of it that is reading; on PostgreSQL also what ``frame search`` does there, the top 5 ranked **in SQL**
  over the stored ``real[]`` score rows (``search.search_in_sql``, checked equal to the in-process answer), and,
  for comparison, over a table with one ``real`` column per attribute (up to ``--sql-max`` objects).
- **ingestion** objects/s: the memory created with its scenes in one transaction (objects, an 8-d embedding and the
  47-column score cache per object) into each engine.

The scores are real outputs of random probes on random 8-d embeddings (what is timed does not depend on their
values). Not a test: the figures depend on the machine and its load; quote them with the machine. PostgreSQL parts
are skipped, with the reason, when no server answers at ``--pg``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.memory.db import DbStore
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.probes.cache import compute_cache
from frame_retrieval.probes.model import ProbeSet
from frame_retrieval.queries.factory import get_decomposer
from frame_retrieval.retrieval import answer_from_scores, rank, score_objects, usable_terms
from frame_retrieval.search import memory_scores, search_in_sql, search_scores
from frame_retrieval.vocab import ATTRIBUTES

QUERY = "a wooden chair with a soft seat, not metal"
D_VIS = 8


#: How the timed runs of one figure are summarised (``--stat``): the median, or the fastest run. On a machine that
#: other jobs load, a sequence of many short numpy calls is preempted more often than one long call, so the median
#: inflates the query time against its floor; the fastest of many runs is the figure to compare there.
STAT: dict[str, Callable[[list[float]], float]] = {"median": statistics.median, "min": min}
_stat: Callable[[list[float]], float] = statistics.median


def _median_ms(fn: Callable[[], Any], repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * _stat(times)


def _probes() -> ProbeSet:
    rng = np.random.default_rng(0)
    k = len(ATTRIBUTES)
    params = {
        "W1": rng.normal(size=(k, D_VIS, 8)), "b1": rng.normal(size=(k, 8)) * 0.1,
        "W2": rng.normal(size=(k, 8, 4)), "b2": np.zeros((k, 4)),
        "W3": rng.normal(size=(k, 4, 1)), "b3": np.zeros((k, 1)),
    }
    return ProbeSet(attributes=list(ATTRIBUTES), input_kind="vis", params=params)


def _scenes(n: int, per_scene: int, probes: ProbeSet) -> list[Scene]:
    rng = np.random.default_rng(n)
    scenes = []
    for s, start in enumerate(range(0, n, per_scene)):
        m = min(per_scene, n - start)
        objects = [ObjectNode(f"o{j}", f"a{j % 97}", "chair", center=(float(j), 0.0, 0.5), size=(0.5, 0.5, 1.0))
                   for j in range(m)]
        scene = Scene(f"s{s:05d}", objects, {"visual": rng.normal(size=(m, D_VIS)).astype(np.float32)})
        compute_cache(scene, probes)
        scenes.append(scene)
    return scenes


def _pg_base(url: str) -> tuple[str | None, str]:
    try:
        import psycopg
    except ImportError:
        return None, "psycopg is not installed (pip install -e '.[postgres]')"
    try:
        with psycopg.connect(url, connect_timeout=3):
            return url, ""
    except psycopg.Error as e:
        return None, str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__


def in_process(n: int, repeat: int, probes: ProbeSet) -> dict[str, float]:
    rng = np.random.default_rng(1)
    S = rng.random((n, len(ATTRIBUTES)), dtype=np.float32)
    F = np.asfortranarray(S)
    ids = [f"o{i}" for i in range(n)]
    dec = get_decomposer("lexicon").decompose(QUERY)
    cols = list(probes.attributes)
    w, e, _ = usable_terms(cols, dec)
    used = [cols.index(a) for a in dict.fromkeys([*w, *e])]
    scores = score_objects(F, cols, dec)
    a_c = answer_from_scores(S, cols, ids, dec, top_k=5)
    a_f = answer_from_scores(F, cols, ids, dec, top_k=5)
    assert a_c == a_f, "the two layouts must give the same answer"
    full = score_objects(S, cols, dec)
    assert [r.row for r in a_c.ranked] == list(np.lexsort((np.arange(n), -full))[:5])
    assert [r.score for r in a_c.ranked] == [float(full[r.row]) for r in a_c.ranked]  # exact, not the bound
    return {
        "columns": float(len(used)),
        "top5_row_major": _median_ms(lambda: answer_from_scores(S, cols, ids, dec, top_k=5), repeat),
        "floor_row_major": _median_ms(lambda: [S[:, j].sum() for j in used], repeat),
        "top5_col_major": _median_ms(lambda: answer_from_scores(F, cols, ids, dec, top_k=5), repeat),
        "floor_col_major": _median_ms(lambda: [F[:, j].sum() for j in used], repeat),
        "score_only": _median_ms(lambda: score_objects(F, cols, dec), repeat),
        "rank5_only": _median_ms(lambda: rank(scores, 5), repeat),
        "unblocked": _median_ms(lambda: rank(score_objects(F, cols, dec), 5), repeat),
        "old_full_sort": _median_ms(lambda: np.lexsort((np.arange(n), -score_objects(S, cols, dec))),
                                    max(1, repeat // 3)),
    }


def database(loc: str, scenes: list[Scene], probes: ProbeSet, repeat: int) -> dict[str, float]:
    n = sum(s.n_objects for s in scenes)
    t0 = time.perf_counter()
    store = DbStore.create(loc, {"source": "bench_scale"}, scenes)
    ingest_s = time.perf_counter() - t0
    dec = get_decomposer("lexicon").decompose(QUERY)
    try:
        parts, computed = memory_scores(store, probes)
        assert not computed and sum(len(p[1]) for p in parts) == n
        want = search_scores(parts, probes.attributes, dec, top_k=5)
        search_ms = _median_ms(
            lambda: search_scores(memory_scores(store, probes)[0], probes.attributes, dec, top_k=5), repeat)
        read_ms = _median_ms(lambda: memory_scores(store, probes), repeat)
        assert want.hits
        sql_ms = None
        if store.engine == "postgresql":  # what `frame search` does on PostgreSQL: the top 5 ranked in the server
            got = search_in_sql(store, probes, dec, 5)
            assert [h.to_json() for h in got.hits] == [h.to_json() for h in want.hits] and not got.computed
            sql_ms = _median_ms(lambda: search_in_sql(store, probes, dec, 5), repeat)
    finally:
        store.close()
    return {"ingest_obj_s": n / ingest_s, "search_ms": search_ms, "read_ms": read_ms, "sql_ms": sql_ms}


def sql_rank(base: str, scenes: list[Scene], probes: ProbeSet, repeat: int) -> float:
    """Top-5 in PostgreSQL over a wide table (one real column per attribute); returns ms (median)."""
    import psycopg

    dec = get_decomposer("lexicon").decompose(QUERY)
    cols = list(probes.attributes)
    w, e, _ = usable_terms(cols, dec)
    den = sum(w.values()) + sum(e.values())
    expr = " + ".join([f"{v!r} * a{cols.index(a)}" for a, v in w.items()]
                      + [f"{v!r} * (1 - a{cols.index(a)})" for a, v in e.items()])
    schema = f"bench_scale_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
        try:
            conn.execute(f'SET search_path TO "{schema}"')
            defs = ", ".join(f"a{j} real" for j in range(len(cols)))
            conn.execute(f"CREATE TABLE wide (scene_id text, row_index bigint, {defs})")
            with conn.cursor() as cur, cur.copy("COPY wide FROM STDIN") as cp:
                for sc in scenes:
                    S = sc.arrays[next(k for k in sc.arrays if k.startswith("cache."))]
                    for i, row in enumerate(S.tolist()):
                        cp.write_row((sc.scene_id, i, *row))
            conn.execute("ANALYZE wide")
            sql = (f"SELECT scene_id, row_index, ({expr}) / {den!r} AS score FROM wide "
                   "ORDER BY score DESC, scene_id, row_index LIMIT 5")
            got = conn.execute(sql).fetchall()
            assert len(got) == min(5, sum(s.n_objects for s in scenes))
            return _median_ms(lambda: conn.execute(sql).fetchall(), repeat)
        finally:
            conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000,100000,1000000", help="object counts, comma-separated")
    ap.add_argument("--per-scene", type=int, default=1000, help="objects per scene of the database memories")
    ap.add_argument("--repeat", type=int, default=7, help="timed runs per figure (median)")
    ap.add_argument("--pg", default="postgresql://root@127.0.0.1:5432/test", help="PostgreSQL URL (a schema of its "
                    "own is made and dropped)")
    ap.add_argument("--stat", choices=sorted(STAT), default="median",
                    help="summary of the timed runs: median, or min (the fastest; for a loaded machine)")
    ap.add_argument("--db-max", type=int, default=10**9, help="largest size for the database parts")
    ap.add_argument("--sql-max", type=int, default=100_000, help="largest size for the in-SQL ranking")
    args = ap.parse_args()
    global _stat
    _stat = STAT[args.stat]
    sizes = [int(s) for s in args.sizes.split(",")]
    probes = _probes()
    pg, why = _pg_base(args.pg)
    if pg is None:
        print(f"PostgreSQL parts skipped: {why}")
    print(f"query: {QUERY!r}; numpy {np.__version__}; times in ms, {args.stat} of {args.repeat}")
    print("| objects | top-5 row-major | floor row-major | top-5 col-major | floor col-major | ratio col-major "
          "| score all + rank | old full sort | search SQLite (read) | search PG in-process (read) | search PG in SQL "
          "| PG wide-table top-5 | ingest SQLite obj/s | ingest PG obj/s |")
    print("|" + "---|" * 14)
    for n in sizes:
        ip = in_process(n, args.repeat, probes)
        row = [f"{n:,}", f"{ip['top5_row_major']:.2f}", f"{ip['floor_row_major']:.2f}",
               f"{ip['top5_col_major']:.2f}", f"{ip['floor_col_major']:.2f}",
               f"{ip['top5_col_major'] / ip['floor_col_major']:.1f}x", f"{ip['unblocked']:.2f}",
               f"{ip['old_full_sort']:.1f}"]
        sq = pgr = None
        sql_ms = None
        if n <= args.db_max:
            scenes = _scenes(n, args.per_scene, probes)
            with tempfile.TemporaryDirectory() as tmp:
                sq = database(str(Path(tmp) / "memory.db"), scenes, probes, max(1, args.repeat // 2))
            if pg is not None:
                schema = f"bench_scale_{uuid.uuid4().hex[:10]}"
                try:
                    pgr = database(f"{pg}?schema={schema}", scenes, probes, max(1, args.repeat // 2))
                finally:
                    import psycopg

                    with psycopg.connect(pg, autocommit=True) as conn:
                        conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')
                if n <= args.sql_max:
                    sql_ms = sql_rank(pg, scenes, probes, max(1, args.repeat // 2))
            del scenes
        row += [f"{sq['search_ms']:.1f} ({sq['read_ms']:.1f})" if sq else "-",
                f"{pgr['search_ms']:.1f} ({pgr['read_ms']:.1f})" if pgr else "-",
                f"{pgr['sql_ms']:.1f}" if pgr and pgr["sql_ms"] is not None else "-",
                f"{sql_ms:.1f}" if sql_ms is not None else "-",
                f"{sq['ingest_obj_s']:,.0f}" if sq else "-",
                f"{pgr['ingest_obj_s']:,.0f}" if pgr else "-"]
        print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()

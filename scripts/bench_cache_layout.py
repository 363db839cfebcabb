"""Measure two layouts of a probe score cache in SQLite and PostgreSQL (the choice behind ``memory/db.py``).

A: one row per object, the scores as one float32 vector (BLOB / BYTEA)  -- what frame_retrieval.memory.db stores;
B: one row per object, one column per attribute (REAL / real).

For each engine and size it prints: write all rows (one transaction), read all rows into a numpy [n, 47] float32
array, and update 100 objects' rows. Synthetic random scores; run ``python scripts/bench_cache_layout.py
[--sizes 10000,100000] [--pg postgresql://root@127.0.0.1:5432/test]``. Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import sqlite3
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

K = 47


def _run(conn: Any, ph: str, blob: str, real: str, n: int, layout: str) -> dict[str, float]:
    rng = np.random.default_rng(0)
    scores = rng.random((n, K), dtype=np.float32)
    ids = [f"o{i}" for i in range(n)]
    cur = conn.cursor()
    cur.execute("DROP TABLE IF EXISTS bench_cache")
    if layout == "A":
        cur.execute(f"CREATE TABLE bench_cache (object_id TEXT PRIMARY KEY, row_index BIGINT, scores {blob})")
        rows: list[tuple[Any, ...]] = [(ids[i], i, scores[i].tobytes()) for i in range(n)]
        ins = f"INSERT INTO bench_cache VALUES ({ph}, {ph}, {ph})"
    else:
        cols = ", ".join(f"a{j} {real}" for j in range(K))
        cur.execute(f"CREATE TABLE bench_cache (object_id TEXT PRIMARY KEY, row_index BIGINT, {cols})")
        rows = [(ids[i], i, *scores[i].tolist()) for i in range(n)]
        ins = f"INSERT INTO bench_cache VALUES ({', '.join([ph] * (K + 2))})"
    conn.commit()
    t0 = time.perf_counter()
    cur.executemany(ins, rows)
    conn.commit()
    t_write = time.perf_counter() - t0
    t0 = time.perf_counter()
    if layout == "A":
        got = cur.execute("SELECT scores FROM bench_cache ORDER BY row_index").fetchall()
        out = np.frombuffer(b"".join(bytes(r[0]) for r in got), dtype="<f4").reshape(n, K)
    else:
        cols = ", ".join(f"a{j}" for j in range(K))
        got = cur.execute(f"SELECT {cols} FROM bench_cache ORDER BY row_index").fetchall()
        out = np.array(got, dtype=np.float32)
    t_read = time.perf_counter() - t0
    assert np.allclose(out, scores, atol=1e-6)
    upd = rng.choice(n, size=min(100, n), replace=False)
    t0 = time.perf_counter()
    if layout == "A":
        cur.executemany(f"UPDATE bench_cache SET scores = {ph} WHERE object_id = {ph}",
                        [(scores[i].tobytes(), ids[i]) for i in upd])
    else:
        sets = ", ".join(f"a{j} = {ph}" for j in range(K))
        cur.executemany(f"UPDATE bench_cache SET {sets} WHERE object_id = {ph}",
                        [(*scores[i].tolist(), ids[i]) for i in upd])
    conn.commit()
    t_upd = time.perf_counter() - t0
    cur.execute("DROP TABLE bench_cache")
    conn.commit()
    return {"write_s": t_write, "read_s": t_read, "update100_s": t_upd}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--pg", default="postgresql://root@127.0.0.1:5432/test")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    engines: list[tuple[str, Any, str, str, str]] = []
    tmp = Path(tempfile.mkdtemp())
    sq = sqlite3.connect(tmp / "bench.db")
    sq.execute("PRAGMA journal_mode = WAL")
    engines.append(("sqlite", sq, "?", "BLOB", "REAL"))
    try:
        import psycopg

        engines.append(("postgresql", psycopg.connect(args.pg), "%s", "BYTEA", "real"))
    except Exception as e:  # a missing server or package: measure SQLite only
        print(f"(PostgreSQL skipped: {e})")
    print("engine      n_objects  layout                 write_s   read_s  update100_s")
    for name, conn, ph, blob, real in engines:
        for n in sizes:
            for layout, label in (("A", "float32 vector/row"), ("B", "47 columns")):
                r = _run(conn, ph, blob, real, n, layout)
                print(f"{name:11s} {n:9d}  {label:20s} {r['write_s']:9.3f} {r['read_s']:8.3f} {r['update100_s']:12.4f}")


if __name__ == "__main__":
    main()

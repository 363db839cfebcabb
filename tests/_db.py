"""Database memories for the tests: a PostgreSQL server to test against (or a skip saying how to get one), fresh
SQLite/PostgreSQL locations (the ``new_location`` fixture of tests/conftest.py), the small world copied into a database, random probes that fit it.

Shared by tests/test_memory_db.py, tests/test_memory_readers.py, tests/test_search.py and
tests/test_service_api.py (test modules do not import each other).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from frame_retrieval.memory import MemoryStore
from frame_retrieval.memory.db import import_folder
from frame_retrieval.probes import ProbeSet
from frame_retrieval.vocab import ATTRIBUTES

PG_SKIP_MESSAGE = (
    "PostgreSQL is not reachable ({why}); these tests need a real server. Run them with one on 127.0.0.1:5432 "
    "(trust auth, database 'test', user root or postgres; e.g. `pg_ctlcluster 15 main start`), or point "
    "FRAME_TEST_POSTGRES_URL=postgresql://USER@HOST:PORT/DBNAME at one. CI sets FRAME_REQUIRE_POSTGRES=1, where "
    "they fail instead of skipping."
)


def pg_base() -> tuple[str | None, str]:
    """The first PostgreSQL URL that accepts a connection, or (None, why not)."""
    try:
        import psycopg
    except ImportError:
        return None, "psycopg is not installed: pip install -e '.[postgres]'"
    env = os.environ.get("FRAME_TEST_POSTGRES_URL")
    urls = [env] if env else ["postgresql://root@127.0.0.1:5432/test", "postgresql://postgres@127.0.0.1:5432/test"]
    why = ""
    for url in urls:
        try:
            with psycopg.connect(url, connect_timeout=3):
                return url, ""
        except psycopg.Error as e:
            why = f"{url}: {str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__}"
    return None, why


def pg_base_or_skip() -> str:
    """The PostgreSQL URL to test against; without one the test skips with :data:`PG_SKIP_MESSAGE` (or fails,
    with ``FRAME_REQUIRE_POSTGRES=1`` as in CI)."""
    base, why = pg_base()
    if base is None:
        msg = PG_SKIP_MESSAGE.format(why=why)
        if os.environ.get("FRAME_REQUIRE_POSTGRES") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return base


def random_probes(small_world_folder: Path, out: Path) -> Path:
    """Random (untrained) probes over every attribute that fit the small world's visual embeddings, saved in
    ``out``: the answers only have to agree between engines, not be good."""
    folder = MemoryStore(small_world_folder)
    d_vis = folder.load(folder.scene_ids()[0]).arrays["visual"].shape[1]
    rng = np.random.default_rng(0)
    k = len(ATTRIBUTES)
    params = {
        "W1": rng.normal(size=(k, d_vis, 8)) * 0.05,
        "b1": rng.normal(size=(k, 8)) * 0.1,
        "W2": rng.normal(size=(k, 8, 4)),
        "b2": np.zeros((k, 4)),
        "W3": rng.normal(size=(k, 4, 1)),
        "b3": np.zeros((k, 1)),
    }
    ProbeSet(attributes=list(ATTRIBUTES), input_kind="vis", params=params).save(out)
    return out


def database_copy(engine: str, small_world_folder: Path, tmp: Path) -> Iterator[str]:
    """The small world copied into a database memory on ``engine`` (an SQLite file under ``tmp``, or a PostgreSQL
    schema of its own, dropped afterwards); yields its location as text. Skips (or, with FRAME_REQUIRE_POSTGRES=1,
    fails) without a PostgreSQL server."""
    if engine == "sqlite":
        loc = str(tmp / "memory.db")
        import_folder(small_world_folder, loc).close()
        yield loc
        return
    base = pg_base_or_skip()
    schema = f"frame_test_{uuid.uuid4().hex[:12]}"
    loc = f"{base}?schema={schema}"
    import_folder(small_world_folder, loc).close()
    yield loc
    import psycopg

    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')

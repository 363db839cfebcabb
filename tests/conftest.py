"""Shared fixtures: the small embedded world, built once per test session."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from tests._db import pg_base_or_skip
from tests._fixtures import require_encoders_extra
from tests._llm_fake import server  # noqa: F401  (the local chat-completions server fixture of the LLM tests)

# Progress lines on stderr depend on how fast the machine is (a loop prints only after it has run a while), and
# CliRunner mixes stderr into `result.output`: keep them out of every test's output. Tests of the progress helper
# set FRAME_PROGRESS themselves (tests/test_cli_frictions.py).
os.environ.setdefault("FRAME_PROGRESS", "off")


@pytest.fixture(scope="session")
def world_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A sentence-embedding cache shared by every world built in this session (rebuilds are cheap)."""
    return tmp_path_factory.mktemp("world-embedding-cache")


@pytest.fixture(scope="session")
def small_world(tmp_path_factory: pytest.TempPathFactory, world_cache_dir: Path) -> Path:
    """The small embedded world (``--size small --seed 0``), built once per session; returns its folder.

    The folder is a memory root (``open_reader(path)``: its ``memory.db``) with ``world.json``, ``assets.json`` and
    the text tower. Building it embeds the captions with the bundled MiniLM: without the ``encoders`` extra every
    test that uses it is skipped (with the install hint), not errored.
    """
    require_encoders_extra()
    from frame_retrieval.world import build_world

    out = tmp_path_factory.mktemp("small-world") / "world"
    return build_world("small", 0, out, cache_dir=world_cache_dir)


@pytest.fixture(scope="session")
def small_protocol(tmp_path_factory: pytest.TempPathFactory, small_world: Path) -> Path:
    """The protocol built on :func:`small_world` (seed 0); returns its folder."""
    from frame_retrieval.protocol import build_protocol

    return build_protocol(small_world, tmp_path_factory.mktemp("small-protocol") / "protocol", seed=0)


@pytest.fixture(scope="session")
def small_world_folder(tmp_path_factory: pytest.TempPathFactory, small_world: Path) -> Path:
    """The small world's memory exported to the JSON + safetensors folder format (``frame memory export``): the
    folder store that the tests compare the database engines against."""
    from frame_retrieval.memory.db import export_folder, open_reader

    with open_reader(small_world) as store:
        return export_folder(store, tmp_path_factory.mktemp("small-world-folder") / "memory")


@pytest.fixture(params=["sqlite", "postgresql"])
def new_location(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Callable[[], str]]:
    """A factory of fresh, empty memory locations on the engine of the parameter (an SQLite file path, or a
    PostgreSQL URL with a schema of its own, dropped at teardown)."""
    made: list[str] = []
    if request.param == "sqlite":

        def new_sqlite() -> str:
            loc = str(tmp_path / f"memory-{len(made)}.db")
            made.append(loc)
            return loc

        yield new_sqlite
        return
    base = pg_base_or_skip()
    schemas: list[str] = []

    def new_pg() -> str:
        schema = f"frame_test_{uuid.uuid4().hex[:12]}"
        schemas.append(schema)
        return f"{base}?schema={schema}"

    yield new_pg
    import psycopg

    with psycopg.connect(base, autocommit=True) as conn:
        for schema in schemas:
            conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')

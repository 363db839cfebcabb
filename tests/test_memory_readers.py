"""Every reader of a memory goes through one entry point (``frame_retrieval.memory.db.open_reader``): the protocol
build, ``frame query`` / ``query_memory``, the service and the probes' cache read a memory folder, an SQLite file and
a PostgreSQL memory alike, and give the same answers from each (real SQLite files, a real PostgreSQL server).

PostgreSQL tests follow ``tests/test_memory_db.py``: they skip with a message saying how to run them when no server
is reachable, and fail instead when ``FRAME_REQUIRE_POSTGRES=1`` (set by ``.ci/run``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from tests._db import database_copy, random_probes
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.memory import MemoryStore
from frame_retrieval.memory.db import (
    DbStore,
    export_folder,
    is_memory,
    location_key,
    memory_location,
    open_reader,
)
from frame_retrieval.probes import ProbeSet
from frame_retrieval.protocol import Protocol, build_protocol
from frame_retrieval.queries.factory import get_decomposer
from frame_retrieval.retrieval import query_memory, retrieve
from frame_retrieval.service import create_app

runner = CliRunner()
#: The scenes every protocol query is answered on (two test scenes of the small world).
N_SCENES = 2


@pytest.fixture(scope="module")
def probes_dir(small_world_folder: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return random_probes(small_world_folder, tmp_path_factory.mktemp("reader-probes") / "probes")


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def db_memory(request: pytest.FixtureRequest, small_world_folder: Path, tmp_path_factory: pytest.TempPathFactory
              ) -> Iterator[str]:
    """The small world in a database memory on the engine of the parameter; yields its location as text."""
    yield from database_copy(request.param, small_world_folder, tmp_path_factory.mktemp("reader-db"))


def _protocol_files(d: Path) -> dict[str, Any]:
    doc = json.loads((d / "protocol.json").read_text())
    root = doc["memory"].pop("root")
    return {"protocol": doc, "root": root, "pairs": (d / "pairs.jsonl").read_bytes(),
            "queries": (d / "queries.json").read_bytes()}


def test_locations_keep_urls_whole() -> None:
    url = "postgresql://me:secret@127.0.0.1:5432/test?schema=s1"
    assert memory_location(url) == url  # a Path would fold the '//'
    assert location_key(url) == "postgresql://me@127.0.0.1:5432/test?schema=s1"  # no password in provenance
    assert location_key("postgresql://me@h/test") == "postgresql://me@h/test"
    assert memory_location("some/dir") == Path("some/dir")
    assert location_key("some/dir") == str(Path("some/dir").resolve())


def test_protocol_build_reads_every_engine_alike(small_world: Path, small_protocol: Path, db_memory: str,
                                                 tmp_path: Path) -> None:
    out = build_protocol(db_memory, tmp_path / "protocol", seed=0)
    got, want = _protocol_files(out), _protocol_files(small_protocol)
    assert got["root"] == location_key(db_memory) and want["root"] == str(small_world.resolve())
    assert got["protocol"] == want["protocol"]  # same splits, pool, counts and memory content hash
    assert got["pairs"] == want["pairs"] and got["queries"] == want["queries"]
    assert memory_location(Protocol.load(out).memory_root or "") == memory_location(location_key(db_memory))
    # the CLI takes the location as text (a postgresql:// URL must reach the store unchanged)
    r = runner.invoke(app, ["protocol", "build", "--memory", db_memory, "--out", str(tmp_path / "cli-protocol")])
    assert r.exit_code == 0, r.output
    assert _protocol_files(tmp_path / "cli-protocol")["pairs"] == want["pairs"]


def test_every_protocol_query_gets_the_same_answer(small_world_folder: Path, small_protocol: Path, probes_dir: Path,
                                                   db_memory: str, tmp_path: Path) -> None:
    protocol = Protocol.load(small_protocol)
    texts = [f.text for forms in protocol.queries.values() for f in forms]
    assert len(texts) == 600
    decomposer = get_decomposer("lexicon")
    decompositions = [decomposer.decompose(t) for t in texts]
    probes = ProbeSet.load(probes_dir)
    with open_reader(db_memory) as store:
        assert isinstance(store, DbStore)
        exported = export_folder(store, tmp_path / "export")
    folder = MemoryStore(small_world_folder)
    scene_ids = protocol.splits["test"][:N_SCENES]
    for sid in scene_ids:
        with open_reader(db_memory) as store:
            db_scene = store.load(sid)
        want_scene, exp_scene = folder.load(sid), MemoryStore(exported).load(sid)
        for dec in decompositions:
            want = retrieve(want_scene, probes, dec, top_k=10).to_json()
            assert want["ranked"], "every protocol query ranks something"
            assert retrieve(db_scene, probes, dec, top_k=10).to_json() == want
            assert retrieve(exp_scene, probes, dec, top_k=10).to_json() == want
    # the library entry point and the CLI, one query per composition on the first scene
    sid = scene_ids[0]
    for forms in protocol.queries.values():
        text = forms[0].text
        a_db, dec_db, _ = query_memory(db_memory, probes_dir, sid, text, top_k=5)
        a_f, dec_f, _ = query_memory(small_world_folder, probes_dir, sid, text, top_k=5)
        assert a_db.to_json() == a_f.to_json() and dec_db == dec_f
    for forms in list(protocol.queries.values())[:10]:
        args = ["query", forms[0].text, "--probes", str(probes_dir), "--scene", sid, "--json"]
        r_db = runner.invoke(app, [*args, "--memory", db_memory])
        r_f = runner.invoke(app, [*args, "--memory", str(small_world_folder)])
        assert r_db.exit_code == 0 and r_f.exit_code == 0, r_db.output + r_f.output
        assert json.loads(r_db.output) == json.loads(r_f.output)


def test_service_and_probes_read_a_database_memory(small_world_folder: Path, probes_dir: Path, db_memory: str) -> None:
    from fastapi.testclient import TestClient

    assert is_memory(db_memory) and is_memory(small_world_folder)
    answers = []
    for memory in (db_memory, str(small_world_folder)):
        client = TestClient(create_app(memory, probes_dir))
        h = client.get("/health").json()
        assert h["n_scenes"] == len(MemoryStore(small_world_folder).scene_ids())
        r = client.post("/query", json={"query": "a wooden chair", "scene_id": "house_000", "top_k": 5})
        assert r.status_code == 200, r.text
        answers.append(r.json())
    assert answers[0] == answers[1]


def test_memory_scenes_lists_a_database_memory(small_world_folder: Path, db_memory: str) -> None:
    want = json.loads(runner.invoke(app, ["memory", "scenes", "--memory", str(small_world_folder), "--json"]).output)
    r = runner.invoke(app, ["memory", "scenes", "--memory", db_memory, "--json"])
    assert r.exit_code == 0, r.output
    got = json.loads(r.output)
    assert got["scenes"] == want["scenes"] and got["meta"] == want["meta"] and got["memory"] == db_memory


def test_a_file_that_is_no_memory_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "notes.txt"
    bad.write_text("hello")
    assert not is_memory(bad) and not is_memory(tmp_path)
    with pytest.raises(ValueError, match="is a file, not a memory root"):
        open_reader(bad)
    with pytest.raises(ValueError, match="holds no memory"):
        open_reader(tmp_path)

"""The scene memory on SQLite and PostgreSQL (``frame_retrieval.memory.db``): real SQLite files and a real PostgreSQL
server, no mocks. Round trip with the folder store on the small world, concurrent writers, a reader beside a writer,
writers killed (SIGKILL, SIGINT) at random points, incremental cache/object updates, migrations, and the
``frame memory info|check|vacuum|export|import`` commands.

PostgreSQL tests connect to ``FRAME_TEST_POSTGRES_URL`` (default: ``postgresql://root@127.0.0.1:5432/test``, then
user ``postgres``); each test makes its own schema and drops it. Without a server they skip with a message saying
how to run them, and they fail instead when ``FRAME_REQUIRE_POSTGRES=1`` (set by ``.ci/run``).
"""

from __future__ import annotations

import copy
import json
import multiprocessing
import os
import random
import signal
import sqlite3
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.memory import Edge, MemoryFormatError, MemoryStore, ObjectNode, Room, Scene, scene_content_hash
from frame_retrieval.memory import db as memdb
from frame_retrieval.memory.db import (
    DbStore,
    MemoryBusyError,
    MemoryExistsError,
    SceneReader,
    create_store,
    export_folder,
    import_folder,
    memory_content_hash,
    open_store,
    write_scenes,
)

_FORK = multiprocessing.get_context("fork")


@pytest.fixture
def location(new_location: Callable[[], str]) -> str:
    return new_location()


# ------------------------------------------------------------------------------------------------------ helpers
def make_scene(scene_id: str, v: int, n: int | None = None) -> Scene:
    """A scene whose every part carries the version ``v`` (so a torn read would show two versions)."""
    n = 1 + v % 7 if n is None else n
    objects = [
        ObjectNode(f"o{j}", f"asset{j}", "chair", labels={"cat_chair": True, "cat_table": False},
                   center=(float(j), 0.5, 0.25), size=(0.5, 0.5, 1.0), room="r0", caption=f"v{v}",
                   short_caption="chair", extra={"v": v})
        for j in range(n)
    ]
    arrays = {
        "visual": np.full((n, 16), v, dtype=np.float32),
        "text": np.full((n, 8), v, dtype=np.float32),
        "cache.p": np.full((n, 3), v, dtype=np.float32),
    }
    edges = [Edge(f"o{j}", "near", f"o{j + 1}") for j in range(n - 1)]
    meta = {"v": v, "caches": {"cache.p": {"attributes": ["cat_chair", "cat_table", "cat_bed"], "v": v}}}
    return Scene(scene_id, objects, arrays, edges, [Room("r0", "kitchen")], meta)


def assert_consistent(scene: Scene) -> None:
    """Every part of a scene made by :func:`make_scene` (or updated by the writers below) carries one version."""
    v = scene.meta["v"]
    assert scene.n_objects == 1 + v % 7
    assert all(o.caption == f"v{v}" and o.extra == {"v": v} for o in scene.objects)
    for name, arr in scene.arrays.items():
        assert arr.shape[0] == scene.n_objects and np.all(arr == v), (name, v)
    assert scene.meta["caches"]["cache.p"]["v"] == v
    assert len(scene.edges) == scene.n_objects - 1


def assert_same_scene(a: Scene, b: Scene) -> None:
    assert a.scene_id == b.scene_id
    assert a.objects == b.objects
    assert a.edges == b.edges
    assert a.rooms == b.rooms
    assert a.meta == b.meta
    assert sorted(a.arrays) == sorted(b.arrays)
    for name in a.arrays:
        assert a.arrays[name].dtype == b.arrays[name].dtype == np.float32
        assert np.array_equal(a.arrays[name], b.arrays[name]), name


# ------------------------------------------------------------------------------------------------------ round trip
def test_round_trip_with_folder_store_on_small_world(small_world_folder: Path, location: str, tmp_path: Path) -> None:
    small_world = small_world_folder  # the small world's memory in the folder format
    folder = MemoryStore(small_world)
    with import_folder(small_world, location) as store:
        assert store.scene_ids() == folder.scene_ids()
        assert store.meta == folder.meta
        for sid in folder.scene_ids():
            assert store.n_objects(sid) == folder.n_objects(sid)
            assert_same_scene(store.load(sid), folder.load(sid))
        assert store.content_hash() == folder.content_hash()
        assert store.check() == []
        out = export_folder(store, tmp_path / "export")
    exported = MemoryStore(out)
    assert exported.content_hash() == folder.content_hash()
    assert exported.content_hash(include_caches=True) == folder.content_hash(include_caches=True)
    for sid in folder.scene_ids():  # byte-identical files: old code reads the export exactly as the original
        for suffix in (".json", ".safetensors"):
            rel = Path("scenes") / f"{sid}{suffix}"
            assert (out / rel).read_bytes() == (small_world / rel).read_bytes(), rel


# ------------------------------------------------------------------------------------------------------ API
def test_save_replace_remove_and_version_counters(location: str) -> None:
    with create_store(location, {"name": "t"}) as store:
        assert store.version() == 0 and len(store) == 0 and store.scene_ids() == []
        store.save(make_scene("b", 1))
        store.save(make_scene("a", 2))
        assert store.scene_ids() == ["b", "a"]  # first-saved order, not sorted
        assert store.version() == 2 and store.scene_version("b") == 1 and store.scene_version("a") == 2
        store.save(make_scene("b", 3))  # replace keeps the position, bumps the scene's version
        assert store.scene_ids() == ["b", "a"] and store.scene_version("b") == 3
        assert_same_scene(store.load("b"), make_scene("b", 3))
        scene, version = store.load_with_version("b")
        assert version == 3 and scene.meta["v"] == 3
        store.remove("b")
        assert store.scene_ids() == ["a"] and "b" not in store and "a" in store
        store.save(make_scene("b", 4))
        assert store.scene_version("b") == 5  # monotonic across remove + re-save: a reader's cached version is stale
        store.set_meta({"name": "u"})
        assert store.meta == {"name": "u"} and store.version() == 6
        with pytest.raises(KeyError, match="has no scene 'c'"):
            store.load("c")
        with pytest.raises(KeyError, match="Did you mean 'a'"):
            store.remove("aa")
        want = memory_content_hash({"name": "u"}, {s: scene_content_hash(store.load(s)) for s in ("a", "b")})
        assert store.content_hash() == want


def test_a_failing_save_changes_nothing(location: str) -> None:
    with create_store(location) as store:
        store.save(make_scene("a", 1))
        before = (store.version(), store.content_hash(include_caches=True))
        bad = make_scene("a", 2)
        bad.arrays["visual"][0, 0] = np.nan
        with pytest.raises(MemoryFormatError, match="NaN"):
            store.save(bad)
        with pytest.raises(MemoryFormatError, match="not a safe file name"):
            store.save(make_scene("../../x", 2))
        with pytest.raises(MemoryFormatError, match="NaN"):  # all-or-nothing: the good scene before it is not kept
            store.save_many([make_scene("new", 1), bad])
        assert (store.version(), store.content_hash(include_caches=True)) == before
        assert store.scene_ids() == ["a"]
        assert_same_scene(store.load("a"), make_scene("a", 1))
        with pytest.raises(MemoryExistsError, match="already exists"):
            create_store(location)


def test_incremental_cache_and_object_updates(new_location: Callable[[], str]) -> None:
    with create_store(new_location()) as store:
        store.save(make_scene("s", 3, n=4))  # objects o0..o3
        ref = make_scene("s", 3, n=4)
        # cache rows for two objects only
        store.update_cache("s", "cache.p", {"attributes": ["x", "y", "z"], "v": 3}, np.full((2, 3), 9.0), ["o1", "o3"])
        got = store.load("s")
        want = ref.arrays["cache.p"].copy()
        want[[1, 3]] = 9.0
        assert np.array_equal(got.arrays["cache.p"], want)
        assert got.meta["caches"]["cache.p"] == {"attributes": ["x", "y", "z"], "v": 3}
        assert np.array_equal(got.arrays["visual"], ref.arrays["visual"])
        # a new cache must cover every object; a wrong column count is refused; nothing changes then
        v = store.version()
        with pytest.raises(ValueError, match="give scores for all 4 objects"):
            store.update_cache("s", "cache.q", {}, np.zeros((1, 2)), ["o0"])
        with pytest.raises(ValueError, match="has 3 columns"):
            store.update_cache("s", "cache.p", {}, np.zeros((1, 5)), ["o0"])
        with pytest.raises(MemoryFormatError, match="NaN"):
            store.update_cache("s", "cache.p", {}, np.full((1, 3), np.nan), ["o0"])
        assert store.version() == v
        store.update_cache("s", "cache.q", {"attributes": ["a"]}, np.arange(4, dtype=np.float32)[:, None])
        # add objects: rows for every array, caches included
        new = store.add_objects("s", [ObjectNode("o9", "asset9", "bed", room="r0")],
                                {"visual": np.ones((1, 16)), "text": np.ones((1, 8)), "cache.p": np.ones((1, 3)),
                                 "cache.q": np.full((1, 1), 7.0)})
        assert list(new) == [4]
        got = store.load("s")
        assert got.object_ids == ["o0", "o1", "o2", "o3", "o9"]
        assert got.arrays["cache.q"][:, 0].tolist() == [0, 1, 2, 3, 7]
        # remove objects: rows, score rows and edges go; the others keep their order
        kept = store.remove_objects("s", ["o1", "o3"])
        assert kept.tolist() == [0, 2, 4]
        got = store.load("s")
        assert got.object_ids == ["o0", "o2", "o9"]
        assert got.arrays["cache.q"][:, 0].tolist() == [0, 2, 7]
        assert np.array_equal(got.arrays["cache.p"], np.array([[3] * 3, [3] * 3, [1] * 3], dtype=np.float32))
        assert got.edges == []  # every edge touched o1 or o3
        store.remove_cache("s", "cache.q")
        got = store.load("s")
        assert "cache.q" not in got.arrays and "cache.q" not in got.meta["caches"]
        assert store.check() == []
        # the stored digests follow the incremental changes: equal to a fresh save of the same scene
        fresh = create_store(new_location())
        try:
            fresh.save(got)
            assert fresh.content_hash(include_caches=True) == store.content_hash(include_caches=True)
        finally:
            fresh.close()


def test_scene_reader_reloads_only_changed_scenes(location: str) -> None:
    with create_store(location) as writer, open_store(location) as store:
        assert isinstance(store, DbStore)
        writer.save_many([make_scene("a", 1), make_scene("b", 2)])
        reader = SceneReader(store)
        a1 = reader.get("a")
        assert reader.get("a") is a1 and reader.loads == 1  # unchanged: served from RAM
        writer.save(make_scene("b", 3))  # another store (another process alike) changes b, not a
        assert reader.get("a") is a1 and reader.loads == 1
        assert reader.get("b").meta["v"] == 3 and reader.loads == 2
        writer.save(make_scene("a", 4))
        assert reader.get("a").meta["v"] == 4 and reader.loads == 3
        writer.remove("a")
        with pytest.raises(KeyError, match="has no scene 'a'"):
            reader.get("a")
        writer.save(make_scene("a", 1))  # re-saved with the old content: a new version all the same
        assert reader.get("a").meta["v"] == 1 and reader.loads == 4


def test_schema_migrations(location: str, monkeypatch: pytest.MonkeyPatch) -> None:
    with create_store(location) as store:
        store.save(make_scene("a", 1))
        assert store.schema_version() == memdb.SCHEMA_VERSION == 2
    # a build with a further migration applies it on open, records it, and keeps the data
    v3 = (3, "test: an extra table", ["CREATE TABLE extra_test (k TEXT PRIMARY KEY)"])
    monkeypatch.setattr(memdb, "MIGRATIONS", [*memdb.MIGRATIONS, v3])
    monkeypatch.setattr(memdb, "SCHEMA_VERSION", 3)
    with open_store(location) as store:
        assert isinstance(store, DbStore)
        assert store.schema_version() == 3
        assert_same_scene(store.load("a"), make_scene("a", 1))
    monkeypatch.undo()
    # this build (schema 2) refuses the newer memory with the fix
    with pytest.raises(MemoryFormatError, match="upgrade frame-retrieval"):
        open_store(location)


def test_a_schema_1_memory_is_upgraded_with_its_scores(location: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A memory written by a schema-1 build opens in this one: migration 2 runs once (on PostgreSQL it converts every
    score row to real[] for ranking in SQL) and every scene, cache included, is as it was."""
    monkeypatch.setattr(memdb, "MIGRATIONS", memdb.MIGRATIONS[:1])
    monkeypatch.setattr(memdb, "SCHEMA_VERSION", 1)
    with create_store(location) as store:
        store.save_many([make_scene("a", 1), make_scene("b", 2, n=5)])
        assert store.schema_version() == 1
    monkeypatch.undo()
    with open_store(location) as store:
        assert isinstance(store, DbStore) and store.schema_version() == 2 and store.check() == []
        assert_same_scene(store.load("a"), make_scene("a", 1))
        assert_same_scene(store.load("b"), make_scene("b", 2, n=5))
        if store.engine == "postgresql":  # the converted rows rank in SQL like fresh ones
            hits = store.rank_sql("cache.p", ["a", "b"], [0, 2], [1.0, 0.5], [False, True], 3)
            assert [(sid, row) for sid, row, *_ in hits] == [("b", 0), ("b", 1), ("b", 2)]
            assert hits[0][3] == (2.0 * 1.0 + (1.0 - 2.0) * 0.5) / 1.5 and hits[0][4] == [2.0, 2.0]


def test_locations_choose_the_engine(tmp_path: Path) -> None:
    folder = MemoryStore.create(tmp_path / "folder")
    folder.save(make_scene("a", 1))
    assert isinstance(open_store(tmp_path / "folder"), MemoryStore)
    with create_store(tmp_path / "dbdir") as s:  # a path without a suffix: <folder>/memory.db
        s.save(make_scene("a", 1))
    assert (tmp_path / "dbdir" / "memory.db").is_file()
    with open_store(tmp_path / "dbdir") as s2:
        assert isinstance(s2, DbStore) and s2.engine == "sqlite" and s2.scene_ids() == ["a"]
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(MemoryFormatError, match="not an SQLite database"):
        open_store(tmp_path / "notes.txt")
    with pytest.raises(MemoryFormatError, match="does not exist"):
        open_store(tmp_path / "missing.db")
    assert not (tmp_path / "missing.db").exists()  # opening never creates a file
    with pytest.raises(MemoryFormatError, match="holds no memory"):
        open_store(tmp_path)


# ------------------------------------------------------------------------------------------------------ concurrency
def _writer(location: str, prefix: str, n: int) -> None:
    with open_store(location) as store:
        for i in range(n):
            store.save(make_scene(f"{prefix}{i}", i))


def test_two_writer_processes_lose_no_write(location: str) -> None:
    create_store(location).close()
    procs = [_FORK.Process(target=_writer, args=(location, p, 25)) for p in ("w1_", "w2_")]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    with open_store(location) as store:
        ids = store.scene_ids()
        assert sorted(ids) == sorted(f"{p}{i}" for p in ("w1_", "w2_") for i in range(25))
        assert len(set(ids)) == 50
        for sid in ids:
            assert_same_scene(store.load(sid), make_scene(sid, int(sid.split("_")[1])))
        assert store.version() == 50 and store.check() == []


def test_a_failed_first_import_leaves_no_memory(location: str, tmp_path: Path) -> None:
    src = _folder_memory(tmp_path / "src")
    st = src / "scenes" / "c.safetensors"
    good = st.read_bytes()
    st.write_bytes(good[:-8] + b"\0" * 8)  # the last scene's arrays no longer match their digest
    with pytest.raises(MemoryFormatError, match="does not match arrays_sha256"):
        import_folder(src, location)
    with pytest.raises(MemoryFormatError, match=r"holds no FRAME memory|does not exist"):
        open_store(location)  # not an empty memory that a rerun would have to --force
    st.write_bytes(good)
    with import_folder(src, location) as store:  # the rerun needs no flag
        assert store.scene_ids() == ["a", "b", "c"] and store.version() == 1


def test_import_of_a_database_folder_says_to_export_it_first(tmp_path: Path) -> None:
    """`frame memory import` reads the folder format; a world folder (memory.db) gets a clear error, not 'no index'."""
    with create_store(tmp_path / "world") as store:
        store.save(make_scene("a", 1))
    with pytest.raises(MemoryFormatError, match=r"holds a database memory \(memory.db\).*export"):
        import_folder(tmp_path / "world", tmp_path / "copy.db")
    assert not (tmp_path / "copy.db").exists()
    result = CliRunner().invoke(app, ["memory", "import", str(tmp_path / "world"), str(tmp_path / "copy.db")])
    assert result.exit_code != 0 and "frame memory export" in result.output


def test_a_writer_that_waits_too_long_gets_a_clear_error(location: str, monkeypatch: pytest.MonkeyPatch) -> None:
    create_store(location).close()
    monkeypatch.setattr(memdb, "LOCK_TIMEOUT_S", 0.5)
    with open_store(location) as store, open_store(location) as holder:
        assert isinstance(store, DbStore) and isinstance(holder, DbStore)
        with holder._write() as cur:  # another writer inside its transaction, holding the memory row
            holder._bump(cur)
            with pytest.raises(MemoryBusyError, match=r"write lock for more than 0\.5 s"):
                store.save(make_scene("a", 1))
        assert store.scene_ids() == []
        store.save(make_scene("a", 1))  # the lock is free again
        assert store.scene_ids() == ["a"]


def _append_import(folder: str, location: str) -> None:
    import_folder(folder, location, append=True).close()


def test_two_concurrent_append_imports_keep_every_scene(location: str, tmp_path: Path) -> None:
    folders = []
    for name in ("A", "B"):
        store = MemoryStore.create(tmp_path / name, {"source": name})
        store.save_many([make_scene(f"{name}{i}", i, n=20) for i in range(15)])
        folders.append(str(tmp_path / name))
    # both start on a memory that does not exist yet: one creates it, the other appends
    procs = [_FORK.Process(target=_append_import, args=(f, location)) for f in folders]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    with open_store(location) as store:
        assert sorted(store.scene_ids()) == sorted(f"{n}{i}" for n in ("A", "B") for i in range(15))
        assert store.check() == []


def _replacer(location: str, n: int, ready: Any, go: Any) -> None:
    with open_store(location) as store:
        ready.set()
        assert go.wait(60)
        for v in range(2, n):
            if v % 4 == 0:  # a cache update touches meta and score rows in one transaction
                scene = store.load("s")
                vv = scene.meta["v"]
                store.save(make_scene("s", v))
                store.update_cache("s", "cache.p", {"attributes": ["cat_chair", "cat_table", "cat_bed"], "v": v},
                                   np.full((1 + v % 7, 3), v, dtype=np.float32))
                assert vv < v
            else:
                store.save(make_scene("s", v))
            store.save(make_scene(f"extra{v % 3}", v))


def test_reader_never_fails_nor_sees_a_torn_scene(location: str) -> None:
    with create_store(location) as store:
        store.save(make_scene("s", 1))
    ready, go = _FORK.Event(), _FORK.Event()
    writer = _FORK.Process(target=_replacer, args=(location, 80, ready, go))
    writer.start()
    assert ready.wait(60)
    loads, versions_seen = 0, set()
    with open_store(location) as reader:  # one store kept open, the hard case for the folder store
        last = 0
        while writer.is_alive() or loads < 5:
            scene, version = reader.load_with_version("s")
            assert_consistent(scene)
            assert version >= last  # never goes back
            last = version
            versions_seen.add(scene.meta["v"])
            for sid in reader.scene_ids():
                assert_consistent(reader.load(sid))
            loads += 1
            go.set()  # the writer starts after the first read, so the reader sees at least two versions
    writer.join(60)
    assert writer.exitcode == 0
    assert loads >= 5 and len(versions_seen) >= 2  # the reader did read while the writer wrote


# ------------------------------------------------------------------------------------------------------ killed writers
#: Kill rounds per operation mix, signal and engine (the issue asks for 20; FRAME_KILL_ROUNDS=N for more or fewer).
KILL_ROUNDS = int(os.environ.get("FRAME_KILL_ROUNDS", "20"))


def _op(state: dict[str, Scene], i: int) -> tuple[str, Any]:
    """Operation ``i`` of the killed writer's deterministic sequence, applied to the model ``state``; returns what
    the store must do: ("save", scene) | ("cache", (scene_id, info, scores, object_ids)) | ("add", (scene_id,
    nodes, rows)) | ("drop", (scene_id, object_ids)) | ("remove", scene_id). The six kinds cycle: a new scene, a
    replace, an incremental cache update, objects added, objects removed, a scene removed."""
    kind = i % 6
    if kind == 0 or not state:  # a new scene
        scene = make_scene(f"k{i}", i, n=40)
        state[scene.scene_id] = scene
        return "save", scene
    sid = sorted(state)[i % len(state)]
    if kind == 1:  # replace
        scene = make_scene(sid, i, n=30 + i % 20)
        state[sid] = scene
        return "save", scene
    if kind == 2:  # incremental cache update of two rows
        scene = copy.deepcopy(state[sid])
        ids = scene.object_ids[:2]
        block = np.full((2, 3), -i, dtype=np.float32)
        scene.arrays["cache.p"][[0, 1]] = block
        info = {"attributes": ["cat_chair", "cat_table", "cat_bed"], "v": -i}
        scene.meta = {**scene.meta, "caches": {**scene.meta["caches"], "cache.p": info}}
        state[sid] = scene
        return "cache", (sid, info, block, ids)
    if kind == 3:  # two objects added, with their rows in every array (score cache included)
        scene = copy.deepcopy(state[sid])
        nodes = [ObjectNode(f"n{i}_{j}", "asset_new", "table", labels={"cat_table": True}, center=(1.0, 2.0, 0.5),
                            size=(1.0, 1.0, 0.75), caption=f"added {i}") for j in range(2)]
        rows = {name: np.full((2, arr.shape[1]), i + 0.5, dtype=np.float32) for name, arr in scene.arrays.items()}
        scene.add_objects(nodes, rows)
        state[sid] = scene
        return "add", (sid, nodes, rows)
    if kind == 4 and state[sid].n_objects > 1:  # the first object removed (its rows, score rows and edges)
        scene = copy.deepcopy(state[sid])
        ids = scene.object_ids[:1]
        scene.remove_objects(ids)
        state[sid] = scene
        return "drop", (sid, ids)
    if len(state) > 2:
        del state[sid]
        return "remove", sid
    scene = make_scene(f"k{i}", i, n=40)
    state[scene.scene_id] = scene
    return "save", scene


def _sigint_raises() -> None:
    """A child started from a background job inherits SIGINT as ignored; make it raise KeyboardInterrupt as an
    interactive Ctrl-C would, so the SIGINT cases test the store and not how pytest was launched."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _killed_writer(location: str, log_path: str) -> None:
    _sigint_raises()
    state: dict[str, Scene] = {}
    with open_store(location) as store, open(log_path, "a", buffering=1) as log:
        log.write("ready\n")
        for i in range(100000):
            what, arg = _op(state, i)
            if what == "save":
                store.save(arg)
            elif what == "cache":
                sid, info, block, ids = arg
                store.update_cache(sid, "cache.p", info, block, ids)
            elif what == "add":
                store.add_objects(*arg)
            elif what == "drop":
                store.remove_objects(*arg)
            else:
                store.remove(arg)
            log.write(f"{i}\n")


def _expected_hash(n_ops: int) -> str:
    state: dict[str, Scene] = {}
    for i in range(n_ops):
        _op(state, i)
    return memory_content_hash({}, {sid: scene_content_hash(s, include_caches=True) for sid, s in state.items()})


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_writer_leaves_exactly_the_committed_changes(
    new_location: Callable[[], str], tmp_path: Path, sig: signal.Signals
) -> None:
    rng = random.Random(sig.value)
    kinds_hit: set[int] = set()
    for round_ in range(KILL_ROUNDS):
        location = new_location()
        create_store(location).close()
        log_path = tmp_path / f"log-{sig.name}-{round_}.txt"
        proc = _FORK.Process(target=_killed_writer, args=(location, str(log_path)))
        proc.start()
        deadline = time.monotonic() + 60
        while not (log_path.exists() and log_path.read_text().startswith("ready\n0\n")):  # one op committed
            assert time.monotonic() < deadline and proc.is_alive()
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.4))
        os.kill(proc.pid, sig)
        proc.join(60)  # an interrupted writer must exit (it rolls back; it must never hang)
        assert proc.exitcode is not None and proc.exitcode != 0
        lines = log_path.read_text().split("\n")[1:-1]  # complete lines only
        logged = len(lines)
        assert logged > 0, "the writer was killed before its first commit; the test proves nothing then"
        with open_store(location) as store:
            assert isinstance(store, DbStore)
            assert store.check() == []
            got = store.content_hash(include_caches=True)
            # committed = the ops logged, or one more (killed between COMMIT and the log line); nothing else
            assert got in (_expected_hash(logged), _expected_hash(logged + 1)), (logged, store.scene_ids())
            assert store.version() in (logged, logged + 1)
        kinds_hit.add(logged % 6)  # the operation that was running (or just committed) when the signal came
    if KILL_ROUNDS >= 20:
        assert len(kinds_hit) >= 3, kinds_hit  # the kills fell during different operations


def _importer(location: str, folders: list[str], log_path: str) -> None:
    """Replace the memory again and again (``--force``), alternately through ``frame memory import``'s function and
    through ``write_scenes``, the writer of ``frame world build`` and every ``frame import``."""
    _sigint_raises()
    with open(log_path, "a", buffering=1) as log:
        log.write("ready\n")
        for i in range(100000):
            folder = folders[i % 2]
            if i % 4 < 2:
                import_folder(folder, location, force=True).close()
            else:
                src = MemoryStore(folder)
                write_scenes(location, src.meta, src.iter_scenes(), force=True)
            log.write(f"{i}\n")


def _creator(locations: list[str], scenes_per_memory: int, log_path: str) -> None:
    """Create new memories one after another (``write_scenes`` into a location that holds none)."""
    _sigint_raises()
    with open(log_path, "a", buffering=1) as log:
        log.write("ready\n")
        for i, loc in enumerate(locations):
            write_scenes(loc, {"n": i}, (make_scene(f"s{j}", j, n=60) for j in range(scenes_per_memory)))
            log.write(f"{i}\n")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_creation_leaves_a_whole_memory_or_none(
    new_location: Callable[[], str], tmp_path: Path, sig: signal.Signals
) -> None:
    n_scenes = 6
    scene_hashes = {f"s{j}": scene_content_hash(make_scene(f"s{j}", j, n=60)) for j in range(n_scenes)}
    rng = random.Random(sig.value + 7)
    for round_ in range(KILL_ROUNDS):
        locations = [new_location() for _ in range(40)]
        log_path = tmp_path / f"create-{sig.name}-{round_}.txt"
        proc = _FORK.Process(target=_creator, args=(locations, n_scenes, str(log_path)))
        proc.start()
        deadline = time.monotonic() + 60
        while not (log_path.exists() and log_path.read_text().startswith("ready\n")):
            assert time.monotonic() < deadline and proc.is_alive()
            time.sleep(0.005)
        time.sleep(rng.uniform(0.01, 0.3))
        os.kill(proc.pid, sig)
        proc.join(60)  # an interrupted writer must exit (it rolls back; it must never hang)
        assert proc.exitcode is not None and proc.exitcode != 0
        done = len(log_path.read_text().split("\n")[1:-1])
        assert done < len(locations), "the creator finished before the kill; the test proves nothing then"
        for i, loc in enumerate(locations[: done + 1]):
            try:
                store = open_store(loc)
            except MemoryFormatError:  # no memory: only the one being created when the signal came
                assert i == done, (i, done)
                write_scenes(loc, {"n": i}, [make_scene("s0", 0, n=60)])  # nothing half-made in the way
                continue
            with store:  # a whole memory: every scene, its meta, intact
                assert store.check() == [] and store.meta == {"n": i}
                assert store.content_hash() == memory_content_hash({"n": i}, scene_hashes), i


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_import_keeps_the_old_or_the_new_memory(location: str, tmp_path: Path, sig: signal.Signals) -> None:
    folders = []
    for name, ids in (("A", [f"a{i}" for i in range(12)]), ("B", [f"b{i}" for i in range(8)])):
        store = MemoryStore.create(tmp_path / name, {"source": name})
        store.save_many([make_scene(sid, i, n=40) for i, sid in enumerate(ids)])
        folders.append(str(tmp_path / name))
    hashes = [MemoryStore(f).content_hash() for f in folders]
    import_folder(folders[1], location).close()
    rng = random.Random(sig.value)
    for round_ in range(KILL_ROUNDS):
        with open_store(location) as store:
            before = store.content_hash()
        log_path = tmp_path / f"import-{sig.name}-{round_}.txt"
        proc = _FORK.Process(target=_importer, args=(location, folders, str(log_path)))
        proc.start()
        deadline = time.monotonic() + 60
        while not (log_path.exists() and log_path.read_text().startswith("ready\n")):
            assert time.monotonic() < deadline and proc.is_alive()
            time.sleep(0.005)
        time.sleep(rng.uniform(0.02, 0.3))
        os.kill(proc.pid, sig)
        proc.join(60)  # an interrupted writer must exit (it rolls back; it must never hang)
        assert proc.exitcode is not None and proc.exitcode != 0
        done = len(log_path.read_text().split("\n")[1:-1])
        allowed = {before if done == 0 else hashes[(done - 1) % 2], hashes[done % 2]}
        with open_store(location) as store:
            assert isinstance(store, DbStore)
            assert store.check() == []
            assert store.content_hash() in allowed, (done, store.scene_ids())  # the whole old or the whole new
            assert store.meta == {"source": "A" if store.content_hash() == hashes[0] else "B"}


# ------------------------------------------------------------------------------------------------------ CLI
runner = CliRunner()


def _folder_memory(root: Path) -> Path:
    store = MemoryStore.create(root, {"source": "test"})
    store.save_many([make_scene("a", 1), make_scene("b", 2), make_scene("c", 3)])
    return root


def test_cli_import_info_check_vacuum_export(location: str, tmp_path: Path) -> None:
    src = _folder_memory(tmp_path / "src")
    r = runner.invoke(app, ["memory", "import", str(src), location])
    assert r.exit_code == 0, r.output
    assert "3 scene(s)" in r.output
    r = runner.invoke(app, ["memory", "info", location, "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["engine"] in ("sqlite", "postgresql")
    assert (doc["n_scenes"], doc["n_objects"]) == (3, 2 + 3 + 4)
    assert doc["scenes"] == [{"scene_id": "a", "n_objects": 2}, {"scene_id": "b", "n_objects": 3},
                             {"scene_id": "c", "n_objects": 4}]
    assert doc["schema_version"] == 2 and doc["meta"] == {"source": "test"}
    r = runner.invoke(app, ["memory", "info", location])
    assert r.exit_code == 0 and "3 scene(s), 9 objects" in r.output
    r = runner.invoke(app, ["memory", "check", location])
    assert r.exit_code == 0 and "intact" in r.output, r.output
    r = runner.invoke(app, ["memory", "vacuum", location])
    assert r.exit_code == 0 and "Vacuumed" in r.output, r.output
    # a second import without --append/--force is refused, the memory untouched
    r = runner.invoke(app, ["memory", "import", str(src), location])
    assert r.exit_code == 2 and "already exists" in r.output and "--force" in r.output
    # --append adds scenes; --force replaces everything (one transaction)
    other = MemoryStore.create(tmp_path / "other", {"source": "other"})
    other.save(make_scene("z", 5))
    r = runner.invoke(app, ["memory", "import", str(tmp_path / "other"), location, "--append"])
    assert r.exit_code == 0 and "4 scene(s)" in r.output, r.output
    r = runner.invoke(app, ["memory", "export", location, str(tmp_path / "exp")])
    assert r.exit_code == 0, r.output
    exp = MemoryStore(tmp_path / "exp")
    assert exp.scene_ids() == ["a", "b", "c", "z"] and exp.meta == {"source": "test"}
    r = runner.invoke(app, ["memory", "import", str(tmp_path / "other"), location, "--force"])
    assert r.exit_code == 0 and "1 scene(s)" in r.output, r.output
    with open_store(location) as store:
        assert store.scene_ids() == ["z"] and store.meta == {"source": "other"}
    r = runner.invoke(app, ["memory", "export", location, str(tmp_path / "exp")])
    assert r.exit_code == 2 and "not an empty folder" in r.output
    # folders work with info/check too
    r = runner.invoke(app, ["memory", "info", str(src), "--json"])
    assert r.exit_code == 0 and json.loads(r.stdout)["engine"] == "folder"
    r = runner.invoke(app, ["memory", "check", str(src)])
    assert r.exit_code == 0


def test_cli_check_names_the_problem(tmp_path: Path) -> None:
    src = _folder_memory(tmp_path / "src")
    db = tmp_path / "m.db"
    import_folder(src, db).close()
    conn = sqlite3.connect(db)
    with conn:
        conn.execute("UPDATE arrays SET data = zeroblob(12) WHERE scene_id = 'b' AND name = 'visual'")
    conn.close()
    r = runner.invoke(app, ["memory", "check", str(db)])
    assert r.exit_code == 1
    assert "scene 'b'" in r.output and "arrays['visual']" in r.output and "1 problem(s)" in r.output
    conn = sqlite3.connect(db)
    with conn:
        conn.execute("UPDATE arrays SET data = ? WHERE scene_id = 'b' AND name = 'visual'",
                     (np.zeros((3, 16), dtype="<f4").tobytes(),))  # well-formed, but not what was saved
    conn.close()
    r = runner.invoke(app, ["memory", "check", str(db)])
    assert r.exit_code == 1 and "scene 'b': content differs from its recorded content_sha256" in r.output
    r = runner.invoke(app, ["memory", "check", str(tmp_path / "nothing.db")])
    assert r.exit_code == 2 and "does not exist" in r.output


def test_postgres_without_psycopg_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "psycopg", None)  # as if the package were not installed
    r = runner.invoke(app, ["memory", "info", "postgresql://root@127.0.0.1:5432/test"])
    assert r.exit_code == 1
    assert "'psycopg' is not installed" in r.output and "pip install -e '.[postgres]'" in r.output

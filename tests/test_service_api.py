"""The /v1 service on a database memory: scene and object writes, following other writers, the token, limits, the
LLM rate limit and cache cap, search and batches, and that the HTTP answer is the library's (``run_query``).

A tiny memory (2 scenes, random visual embeddings) and random probes (numpy only); every write test runs on SQLite
and on PostgreSQL (skipped without a server, failing in CI, as ``tests/test_memory_db.py``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

from fastapi.testclient import TestClient
from tests._fixtures import random_probe_set

from frame_retrieval.memory.db import DbStore, create_store, open_store
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.probes import cache_name, cache_status, ensure_cache
from frame_retrieval.probes.model import ProbeSet
from frame_retrieval.retrieval import query_memory
from frame_retrieval.service import ServiceLimits, create_app
from frame_retrieval.service.core import CappedCache, RateLimiter

D = 6
ATTRS = ["cat_table", "cat_chair", "mat_wood", "mat_metal", "super_seating_furniture"]


def _scene(scene_id: str, n: int, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    cats = ["Table", "Chair", "Cabinet"]
    return Scene(
        scene_id=scene_id,
        objects=[ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category=cats[i % 3], room="r0",
                            center=(float(i), 1.0, 0.5), size=(0.5, 0.5, 1.0), caption=f"a {cats[i % 3].lower()}")
                 for i in range(n)],
        arrays={"visual": rng.normal(size=(n, D)).astype(np.float32)},
        rooms=[Room("r0", "kitchen")],
    )


def _obj(oid: str, seed: int, **fields: Any) -> dict[str, Any]:
    vec = np.random.default_rng(seed).normal(size=D).round(4).tolist()
    return {"object_id": oid, "category": "Table", "center": [1.0, 2.0, 0.4], "size": [1.0, 0.8, 0.8],
            "room": "r0", "caption": "a new table", "embeddings": {"visual": vec}, **fields}


@pytest.fixture
def probes_dir(tmp_path: Path) -> Path:
    random_probe_set(ATTRS, D).save(tmp_path / "probes")
    return tmp_path / "probes"


@pytest.fixture
def memory(new_location: Callable[[], str], probes_dir: Path) -> str:
    loc = new_location()
    store = create_store(loc, {"source": "test"})
    cached = _scene("house_000", 6, 1)
    ensure_cache(cached, ProbeSet.load(probes_dir))
    store.save(cached)
    store.save(_scene("house_001", 4, 2))  # no stored cache: the service computes it in RAM
    store.close()
    return loc


def _client(memory: str, probes_dir: Path, **kw: Any) -> TestClient:
    return TestClient(create_app(memory, probes_dir, **kw))


def _stored(memory: str, scene_id: str) -> Scene:
    store = open_store(memory)
    try:
        return store.load(scene_id)
    finally:
        if isinstance(store, DbStore):
            store.close()


def _rank(c: TestClient, scene_id: str, query: str = "a wooden table") -> list[str]:
    r = c.post("/v1/query", json={"scene_id": scene_id, "query": query, "top_k": None})
    assert r.status_code == 200, r.text
    return [o["object_id"] for o in r.json()["ranked"]]


# ------------------------------------------------------------------------------------------------ scenes
def test_scene_create_get_replace_delete(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    body = {"scene_id": "kitchen_1", "rooms": [{"room_id": "r0", "room_type": "kitchen"}],
            "objects": [_obj("t1", 1), _obj("t2", 2, category="Chair")], "edges": [["t2", "near", "t1"]]}
    r = c.post("/v1/scenes", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["scene_id"] == "kitchen_1" and r.json()["n_objects"] == 2 and r.json()["created"] is True
    assert [s["scene_id"] for s in c.get("/v1/scenes").json()["scenes"]] == ["house_000", "house_001", "kitchen_1"]
    got = c.get("/v1/scenes/kitchen_1").json()
    assert [o["object_id"] for o in got["objects"]] == ["t1", "t2"] and got["edges"] == [["t2", "near", "t1"]]
    assert got["objects"][0]["center"] == [1.0, 2.0, 0.4] and got["arrays"] == {"visual": D}
    stored = _stored(memory, "kitchen_1")
    assert cache_status(stored, ProbeSet.load(probes_dir)) == "valid"  # the cache was stored with the scene
    assert set(_rank(c, "kitchen_1")) == {"t1", "t2"}
    r = c.post("/v1/scenes", json=body)
    assert r.status_code == 409 and "exists already" in r.json()["detail"] and "PUT" in r.json()["detail"]
    r = c.put("/v1/scenes/kitchen_1", json={"objects": [_obj("t3", 3, room=None)]})
    assert r.status_code == 200, r.text
    assert r.json()["created"] is False and r.json()["n_objects"] == 1
    assert _rank(c, "kitchen_1") == ["t3"]
    r = c.delete("/v1/scenes/kitchen_1")
    assert r.status_code == 200 and r.json() == {"scene_id": "kitchen_1", "deleted": True}
    r = c.get("/v1/scenes/kitchen_1")
    assert r.status_code == 404 and r.json()["scene_id"] == "kitchen_1"
    assert c.delete("/v1/scenes/kitchen_1").status_code == 404
    assert "kitchen_1" not in open_store(memory)


def test_scene_body_errors_name_the_field(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    r = c.post("/v1/scenes", json={"scene_id": "x", "objects": [_obj("a", 1), _obj("b", 2, embeddings={})]})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][:3] == ["body", "objects", 1]
    r = c.post("/v1/scenes", json={"scene_id": "x", "objects": [_obj("a", 1, embeddings={"visual": [1.0, 2.0]})]})
    assert r.status_code == 422 and "read 6 numbers" in r.json()["detail"][0]["msg"]
    r = c.post("/v1/scenes", json={"scene_id": "x", "objects": [_obj("a", 1, embeddings={"text": [1.0] * D})]})
    assert r.status_code == 422 and "'visual'" in r.json()["detail"][0]["msg"]
    r = c.post("/v1/scenes", json={"scene_id": "x", "objekts": []})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "objekts"]
    r = c.post("/v1/scenes", json={"scene_id": "x", "objects": [_obj("a", 1), _obj("a", 2)]})
    assert r.status_code == 422 and "a" in json.dumps(r.json())
    assert "x" not in open_store(memory)  # nothing was written


# ------------------------------------------------------------------------------------------------ objects
def test_objects_add_update_remove_write_only_their_rows(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    probes = ProbeSet.load(probes_dir)
    name = cache_name(probes)
    before = _stored(memory, "house_000")
    r = c.post("/v1/scenes/house_000/objects", json={"objects": [_obj("new1", 7), _obj("new2", 8)]})
    assert r.status_code == 200, r.text
    assert r.json()["n_objects"] == 8
    after = _stored(memory, "house_000")
    assert after.object_ids == [*before.object_ids, "new1", "new2"]
    assert cache_status(after, probes) == "valid"
    # the old objects' score rows are untouched; the new rows are the probes' scores
    assert np.array_equal(after.arrays[name][:6], before.arrays[name])
    expected = probes.predict(after.arrays["visual"][6:])
    assert np.allclose(after.arrays[name][6:], expected, atol=1e-6)
    assert "new1" in _rank(c, "house_000")
    # update: fields and embedding; its score row follows
    vec = (np.ones(D) * 0.5).tolist()
    r = c.put("/v1/scenes/house_000/objects/new1", json={"category": "Chair", "embeddings": {"visual": vec}})
    assert r.status_code == 200, r.text
    upd = _stored(memory, "house_000")
    row = upd.index_of("new1")
    assert upd.objects[row].category == "Chair" and np.allclose(upd.arrays["visual"][row], 0.5)
    assert np.allclose(upd.arrays[name][row], probes.predict(np.full((1, D), 0.5, np.float32))[0], atol=1e-6)
    assert np.array_equal(upd.arrays[name][:6], before.arrays[name]) and cache_status(upd, probes) == "valid"
    assert c.get("/v1/scenes/house_000").json()["objects"][row]["category"] == "Chair"
    # remove one, then several
    assert c.delete("/v1/scenes/house_000/objects/new2").json()["n_objects"] == 7
    r = c.post("/v1/scenes/house_000/objects/remove", json={"object_ids": ["new1", "o0"]})
    assert r.status_code == 200 and r.json()["n_objects"] == 5
    final = _stored(memory, "house_000")
    assert final.object_ids == ["o1", "o2", "o3", "o4", "o5"] and cache_status(final, probes) == "valid"
    assert np.array_equal(final.arrays[name], before.arrays[name][1:])
    store = open_store(memory)
    assert isinstance(store, DbStore) and store.check() == []
    store.close()


def test_object_errors(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    r = c.post("/v1/scenes/house_000/objects", json={"objects": [_obj("o1", 1)]})
    assert r.status_code == 422 and "already in scene" in r.json()["detail"][0]["msg"]
    r = c.post("/v1/scenes/house_000/objects", json={"objects": [_obj("z", 1, embeddings={"visual": [1.0] * 5})]})
    assert r.status_code == 422 and "dimension 5" in r.json()["detail"][0]["msg"]
    assert r.json()["detail"][0]["loc"] == ["body", "objects", 0, "embeddings", "visual"]
    raw = json.dumps({"objects": [_obj("z", 1, embeddings={"visual": [1.0] * 5 + [1e39]})]})
    r = c.post("/v1/scenes/house_000/objects", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "finite" in r.json()["detail"][0]["msg"]
    body = {"objects": [_obj("z", 1)]}
    text = json.dumps(body).replace(json.dumps(body["objects"][0]["embeddings"]["visual"]),
                                    "[NaN" + ", 1.0" * (D - 1) + "]")
    r = c.post("/v1/scenes/house_000/objects", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "finite" in r.json()["detail"][0]["msg"]
    r = c.post("/v1/scenes/nope/objects", json={"objects": [_obj("z", 1)]})
    assert r.status_code == 404 and r.json()["scene_id"] == "nope"
    r = c.put("/v1/scenes/house_000/objects/ghost", json={"category": "Chair"})
    assert r.status_code == 404 and r.json()["object_ids"] == ["ghost"]
    r = c.post("/v1/scenes/house_000/objects/remove", json={"object_ids": ["o1", "ghost"]})
    assert r.status_code == 404 and "nothing was removed" in r.json()["detail"]
    assert _stored(memory, "house_000").n_objects == 6  # no error wrote anything


def test_service_follows_other_writers(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    assert _rank(c, "house_001")
    store = open_store(memory)
    assert isinstance(store, DbStore)
    store.save(_scene("house_002", 3, 9))  # another process (here: another connection) writes
    scene = store.load("house_001")
    scene.remove_objects(["o0"])
    store.save(scene)
    store.remove("house_000")
    store.close()
    assert [s["scene_id"] for s in c.get("/v1/scenes").json()["scenes"]] == ["house_001", "house_002"]
    assert "o0" not in _rank(c, "house_001") and len(_rank(c, "house_002")) == 3
    assert c.post("/v1/query", json={"scene_id": "house_000", "query": "a table"}).status_code == 404


def test_refresh_s_spaces_the_version_checks(memory: str, probes_dir: Path) -> None:
    app = create_app(memory, probes_dir, refresh_s=3600)
    c = TestClient(app)
    store = open_store(memory)
    assert isinstance(store, DbStore)
    store.save(_scene("house_009", 2, 3))
    store.close()
    assert "house_009" not in {s["scene_id"] for s in c.get("/v1/scenes").json()["scenes"]}  # not checked yet
    app.state.service.sync(force=True)
    assert "house_009" in {s["scene_id"] for s in c.get("/v1/scenes").json()["scenes"]}


def test_two_workers_see_each_others_writes(memory: str, probes_dir: Path) -> None:
    a, b = _client(memory, probes_dir), _client(memory, probes_dir)  # two workers: two services, one memory
    assert a.post("/v1/scenes/house_001/objects", json={"objects": [_obj("from_a", 4)]}).status_code == 200
    assert "from_a" in _rank(b, "house_001")
    assert b.post("/v1/scenes/house_001/objects", json={"objects": [_obj("from_b", 5)]}).status_code == 200
    r = a.post("/v1/scenes/house_001/objects", json={"objects": [_obj("from_b", 6)]})  # a has followed b: the id is taken
    assert r.status_code == 422 and "from_b" in r.json()["detail"][0]["msg"]
    assert {"from_a", "from_b"} <= set(_rank(a, "house_001"))
    stored = _stored(memory, "house_001")
    assert cache_status(stored, ProbeSet.load(probes_dir)) == "valid" and stored.n_objects == 6


def test_write_caches_stores_computed_cache(memory: str, probes_dir: Path) -> None:
    probes = ProbeSet.load(probes_dir)
    assert cache_status(_stored(memory, "house_001"), probes) == "missing"
    c = _client(memory, probes_dir, write_caches=True)
    assert cache_status(_stored(memory, "house_001"), probes) == "valid"
    assert c.get("/v1/health").json()["caches"]["computed"] == 1


def test_folder_memory_is_read_only_with_the_fix(tmp_path: Path, probes_dir: Path) -> None:
    store = MemoryStore.create(tmp_path / "mem", {})
    store.save(_scene("s", 3, 1))
    c = _client(str(tmp_path / "mem"), probes_dir)
    assert c.get("/v1/health").json()["store"]["writable"] is False
    for r in (c.post("/v1/scenes", json={"scene_id": "t"}), c.delete("/v1/scenes/s"),
              c.post("/v1/scenes/s/objects", json={"objects": [_obj("x", 1)]})):
        assert r.status_code == 409 and "frame memory import" in r.json()["detail"]
    assert _rank(c, "s")


# ------------------------------------------------------------------------------------------------ reading
def test_http_answer_is_the_library_answer(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    q = "a wooden table, preferably not metal"
    fast = c.post("/v1/query", json={"scene_id": "house_000", "query": q, "top_k": 3}).json()
    answer, decomposition, _ = query_memory(memory, probes_dir, "house_000", q, top_k=3)
    lib = {**answer.to_json(), "query": q, "top_k": 3, "decomposition": decomposition}
    assert fast == json.loads(json.dumps(lib))
    # the FastAPI route (a body the fast path leaves to it) gives the same answer
    routed = c.post("/v1/query", json={"scene_id": "house_000", "query": q, "top_k": 3, "backend": "lexicon"},
                    headers={"x-test": "1"}).json()
    assert routed == fast
    assert c.post("/query", json={"scene_id": "house_000", "query": q, "top_k": 3}).json() == fast  # old path


def test_batch_and_search(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir, service_limits=ServiceLimits(max_batch=3))
    items = [{"scene_id": "house_000", "query": "a wooden table"}, {"scene_id": "nope", "query": "a chair"},
             {"scene_id": "house_001", "query": "a metal chair", "top_k": 2}]
    r = c.post("/v1/query/batch", json={"queries": items})
    assert r.status_code == 200, r.text
    res = r.json()["results"]
    assert [x["status"] for x in res] == [200, 404, 200] and res[1]["error"]["scene_id"] == "nope"
    one = c.post("/v1/query", json=items[2]).json()
    assert res[2]["answer"] == one
    r = c.post("/v1/query/batch", json={"queries": items + items})
    assert r.status_code == 422 and "at most 3" in json.dumps(r.json())
    s = c.post("/v1/search", json={"query": "a wooden table", "top_k": 4}).json()
    assert s["n_scenes"] == 2 and s["n_objects"] == 10 and len(s["hits"]) == 4
    scores = [h["score"] for h in s["hits"]]
    assert scores == sorted(scores, reverse=True)
    best = s["hits"][0]
    top = c.post("/v1/query", json={"scene_id": best["scene_id"], "query": "a wooden table", "top_k": 1}).json()
    assert top["ranked"][0]["object_id"] == best["object_id"] and top["ranked"][0]["score"] == best["score"]
    only = c.post("/v1/search", json={"query": "a wooden table", "scene_ids": ["house_001"]}).json()
    assert {h["scene_id"] for h in only["hits"]} == {"house_001"}
    assert c.post("/v1/search", json={"query": "a table", "scene_ids": ["nope"]}).status_code == 404
    assert c.get("/v1/vocabulary").json()["n_attributes"] == 47


# ------------------------------------------------------------------------------------------------ security
def test_token_is_required_for_every_api_request(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir, token="s3cret")
    for method, path, body in (("get", "/v1/health", None), ("get", "/v1/scenes", None),
                               ("post", "/v1/query", {"scene_id": "house_000", "query": "a table"}),
                               ("post", "/query", {"scene_id": "house_000", "query": "a table"}),
                               ("delete", "/v1/scenes/house_000", None)):
        r = getattr(c, method)(path, **({"json": body} if body else {}))
        assert r.status_code == 401, (path, r.text)
        assert "Authorization: Bearer" in r.json()["detail"] and r.headers["www-authenticate"].startswith("Bearer")
    r = c.get("/v1/health", headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 401 and "wrong" in r.json()["detail"]
    r = c.get("/v1/health", headers={"Authorization": "Basic s3cret"})
    assert r.status_code == 401 and "'Basic'" in r.json()["detail"]
    ok = {"Authorization": "Bearer s3cret"}
    assert c.get("/v1/health", headers=ok).status_code == 200
    assert c.post("/v1/query", json={"scene_id": "house_000", "query": "a table"}, headers=ok).status_code == 200
    assert "house_000" in open_store(memory)  # the refused DELETE changed nothing
    # the page, the docs shell and the schema are public (no memory data in them)
    for path in ("/ui", "/docs", "/openapi.json", "/static/swagger/swagger-ui-bundle.js"):
        assert c.get(path).status_code == 200, path


def test_unknown_paths_and_methods_say_where_the_api_is(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    r = c.get("/v2/query")
    assert r.status_code == 404 and "under /v1" in r.json()["detail"] and "/docs" in r.json()["detail"]
    r = c.patch("/v1/scenes/house_000", json={})
    assert r.status_code == 405 and "PATCH /v1/scenes/house_000 is not allowed" in r.json()["detail"]
    assert "POST /v1/query" in c.get("/").json()["endpoints"]


def test_docs_work_offline(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir)
    html = c.get("/docs").text
    assert "/static/swagger/swagger-ui-bundle.js" in html and "cdn" not in html.lower()
    js = c.get("/static/swagger/swagger-ui-bundle.js")
    assert js.status_code == 200 and len(js.content) > 100_000
    assert c.get("/static/swagger/swagger-ui.css").status_code == 200
    paths = c.get("/openapi.json").json()["paths"]
    assert {"/v1/query", "/v1/query/batch", "/v1/search", "/v1/scenes", "/v1/scenes/{scene_id}",
            "/v1/scenes/{scene_id}/objects", "/v1/scenes/{scene_id}/objects/{object_id}"} <= set(paths)
    assert "/query" not in paths  # the old aliases are hidden


def test_body_limits(memory: str, probes_dir: Path) -> None:
    c = _client(memory, probes_dir, service_limits=ServiceLimits(max_write_body_bytes=2000, max_objects=2))
    r = c.post("/v1/query", json={"scene_id": "house_000", "query": "x" * 70_000})
    assert r.status_code == 413 and "65,536" in r.json()["detail"]
    r = c.post("/v1/scenes/house_000/objects", json={"objects": [_obj(f"n{i}", i) for i in range(20)]})
    assert r.status_code == 413 and "writes and batches" in r.json()["detail"]
    c2 = _client(memory, probes_dir, service_limits=ServiceLimits(max_objects=2))
    r = c2.post("/v1/scenes/house_000/objects", json={"objects": [_obj(f"n{i}", i) for i in range(3)]})
    assert r.status_code == 422 and "at most 2 objects" in r.json()["detail"][0]["msg"]


class _FakeLLM:
    name = "llm"

    def __init__(self) -> None:
        self.calls = 0

    def decompose(self, text: str) -> Any:
        from frame_retrieval.queries.base import Decomposition

        self.calls += 1
        return Decomposition(weights={"cat_table": 1.0}, backend="llm")


def test_llm_requests_are_rate_limited_per_client(memory: str, probes_dir: Path) -> None:
    app = create_app(memory, probes_dir, service_limits=ServiceLimits(llm_burst=2, llm_per_minute=1))
    fake = _FakeLLM()
    app.state.service._decomposers["llm"] = fake
    c = TestClient(app)
    body = {"scene_id": "house_000", "query": "a table", "backend": "llm"}
    assert [c.post("/v1/query", json=body).status_code for _ in range(2)] == [200, 200]
    r = c.post("/v1/query", json=body)
    assert r.status_code == 429 and "per minute" in r.json()["detail"] and float(r.headers["retry-after"]) >= 1
    assert r.json()["retry_after_s"] > 0 and fake.calls == 2
    r = c.post("/v1/decompose", json={"query": "a table", "backend": "llm"})
    assert r.status_code == 429
    # a batch costs one per LLM query; more than a burst is refused outright
    items = [body] * 3
    r = c.post("/v1/query/batch", json={"queries": items})
    assert r.status_code == 429 and "at most 2 at once" in r.json()["detail"]
    # lexicon requests are not limited
    assert all(c.post("/v1/query", json={**body, "backend": "lexicon"}).status_code == 200 for _ in range(5))


def test_rate_limiter_refills_and_caps_clients() -> None:
    now = [0.0]
    lim = RateLimiter(per_minute=60, burst=1, max_clients=2, clock=lambda: now[0])
    assert lim.take("a") == 0.0 and lim.take("a") == pytest.approx(1.0)
    now[0] = 1.0
    assert lim.take("a") == 0.0
    lim.take("b")
    lim.take("c")
    assert len(lim._buckets) == 2


def test_llm_cache_is_capped(tmp_path: Path) -> None:
    from frame_retrieval.llm.cache import JsonCache

    inner = JsonCache(tmp_path, "decompose")
    cache = CappedCache(inner, cap=2)
    for i in range(5):
        cache.put(f"{i:02x}" * 4, {"i": i})
    assert cache.added == 2 and cache.refused == 3
    assert len(list((tmp_path / "decompose").rglob("*.json"))) == 2
    assert cache.get("00" * 4) == {"i": 0} and cache.get("04" * 4) is None


def test_service_limits_are_validated() -> None:
    with pytest.raises(ValueError, match="max_batch"):
        ServiceLimits(max_batch=0)
    with pytest.raises(ValueError, match="llm_per_minute"):
        ServiceLimits(llm_per_minute=float("nan"))


# ------------------------------------------------------------------------------------------------ one query path
def test_frame_method_ranks_through_run_query(memory: str, probes_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import frame_retrieval.retrieval as retrieval
    from frame_retrieval.methods.frame import FrameRetriever
    from frame_retrieval.queries import get_decomposer

    probes = ProbeSet.load(probes_dir)
    method = FrameRetriever("vis")
    method.probes_, method.decomposer_, method.columns_ = probes, get_decomposer("lexicon"), list(probes.attributes)
    method._scene_cache = {}
    calls: list[str] = []
    real = retrieval.run_query
    monkeypatch.setattr(retrieval, "run_query", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    scene = _stored(memory, "house_000")
    result = method.rank(scene, "a wooden table, preferably not metal", "wood_table")
    assert calls == ["a wooden table, preferably not metal"]
    c = _client(memory, probes_dir)
    assert result.object_ids == _rank(c, "house_000", "a wooden table, preferably not metal")


def test_workers_start_processes_that_build_the_app_from_settings(
    memory: str, probes_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import uvicorn

    from frame_retrieval.service import server

    seen: dict[str, Any] = {}
    monkeypatch.setenv(server.SETTINGS_ENV, "")  # restored after the test
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: seen.update(app=app, **kw))
    settings = {"memory": memory, "probes": str(probes_dir), "token": "t0k", "refresh_s": 0.5,
                "service_limits": {"max_batch": 7}}
    server.serve_settings(settings, host="127.0.0.1", port=8123, workers=3)
    assert seen["app"] == "frame_retrieval.service.server:worker_app" and seen["factory"] is True
    assert seen["workers"] == 3 and seen["host"] == "127.0.0.1"
    app = server.worker_app()  # what each worker process runs: the settings come through the environment
    assert app.state.token == "t0k" and app.state.service.limits.max_batch == 7 and app.state.service.refresh_s == 0.5
    with pytest.raises(server.TokenRequiredError, match="--token"):
        server.serve_settings({**settings, "token": None}, host="0.0.0.0", workers=2)

"""The HTTP service: every endpoint, error responses, equality with retrieval.retrieve, the `frame serve` defaults.

Builds a tiny memory (2 scenes) and tiny random probes (numpy only, no torch, no training) in a temp folder.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

from fastapi.testclient import TestClient
from tests._fixtures import random_probe_set

from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.probes import ProbeSet, cache_name, ensure_cache
from frame_retrieval.queries import get_decomposer
from frame_retrieval.retrieval import retrieve
from frame_retrieval.service import FrameService, create_app
from frame_retrieval.vocab import ATTRIBUTES, FAMILIES

D_VIS = 6
ATTRS = ["cat_table", "cat_chair", "mat_wood", "mat_metal", "super_seating_furniture"]


def _probes() -> ProbeSet:
    return random_probe_set(ATTRS, D_VIS, skipped={"mat_leather": "too few positives"})


def _scene(scene_id: str, n: int, seed: int) -> Scene:
    rng = np.random.default_rng(seed)
    cats = ["Table", "Chair", "Cabinet"]
    return Scene(
        scene_id=scene_id,
        objects=[
            ObjectNode(
                object_id=f"{scene_id}_o{i}",
                asset_id=f"a{i}",
                category=cats[i % 3],
                room="r0",
                caption=f"Type: a {cats[i % 3].lower()} number {i}. Material: wood. " + "x" * 100,
                short_caption=f"a {cats[i % 3].lower()} number {i}" if i % 2 == 0 else "",
            )
            for i in range(n)
        ],
        arrays={"visual": rng.normal(size=(n, D_VIS)).astype(np.float32)},
        rooms=[Room("r0", "living_room")],
    )


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("service")
    probes = _probes()
    probes.save(root / "probes")
    store = MemoryStore.create(root / "mem", {"source": "test"})
    cached = _scene("house_000", 7, 1)
    ensure_cache(cached, probes)  # one scene with a valid stored cache, one without
    store.save(cached)
    store.save(_scene("house_001", 4, 2))
    index_before = (root / "mem" / "memory.json").read_bytes()
    app = create_app(root / "mem", root / "probes")
    return {"root": root, "probes": probes, "client": TestClient(app), "app": app, "index_before": index_before}


def test_health_reports_what_is_loaded(env: dict[str, Any]) -> None:
    r = env["client"].get("/v1/health")
    assert r.status_code == 200
    h = r.json()
    assert h["status"] == "ok" and h["n_scenes"] == 2 and h["n_objects"] == 11
    assert h["probes"] == {"hash": env["probes"].hash, "input_kind": "vis", "n_attributes": len(ATTRS)}
    assert h["caches"] == {"from_disk": 1, "computed": 1}
    assert h["default_backend"] == "lexicon" and "oracle" in h["backends"]


def test_caches_live_in_ram_and_memory_on_disk_is_untouched(env: dict[str, Any]) -> None:
    service: FrameService = env["app"].state.service
    assert all(cache_name(env["probes"]) in s.arrays for s in service.scenes.values())
    assert (env["root"] / "mem" / "memory.json").read_bytes() == env["index_before"]
    assert cache_name(env["probes"]) not in MemoryStore(env["root"] / "mem").load("house_001").arrays


def test_write_caches_saves_computed_caches(env: dict[str, Any], tmp_path: Path) -> None:
    store = MemoryStore.create(tmp_path / "mem", {})
    store.save(_scene("s", 3, 5))
    FrameService(tmp_path / "mem", env["root"] / "probes", write_caches=True, progress=False)
    assert cache_name(env["probes"]) in MemoryStore(tmp_path / "mem").load("s").arrays


def test_scenes_and_objects(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.get("/v1/scenes")
    assert r.status_code == 200
    assert r.json() == {
        "scenes": [
            {"scene_id": "house_000", "n_objects": 7, "n_rooms": 1},
            {"scene_id": "house_001", "n_objects": 4, "n_rooms": 1},
        ]
    }
    r = c.get("/v1/scenes/house_001/objects")
    assert r.status_code == 200
    body = r.json()
    assert body["scene_id"] == "house_001" and body["n_objects"] == 4
    objs = body["objects"]
    assert [o["object_id"] for o in objs] == [f"house_001_o{i}" for i in range(4)]
    assert [o["row"] for o in objs] == [0, 1, 2, 3]
    assert objs[0] == {"object_id": "house_001_o0", "row": 0, "category": "Table",
                       "short_caption": "a table number 0", "room": "r0"}
    # no short caption: the full caption, cut short
    assert objs[1]["short_caption"].startswith("Type: a chair number 1") and len(objs[1]["short_caption"]) <= 80


def test_unknown_scene_is_404_with_close_ids(env: dict[str, Any]) -> None:
    c = env["client"]
    for r in (
        c.get("/v1/scenes/house_00/objects"),
        c.post("/v1/query", json={"scene_id": "house_00", "query": "a wooden table"}),
    ):
        assert r.status_code == 404
        body = r.json()
        assert "house_00" in body["detail"] and "Did you mean" in body["detail"]
        assert body["scene_id"] == "house_00" and "house_000" in body["close"]
    r = c.get("/v1/scenes/zzz/objects")
    assert r.status_code == 404 and r.json()["close"] == [] and "GET /v1/scenes" in r.json()["detail"]


def test_vocabulary(env: dict[str, Any]) -> None:
    r = env["client"].get("/v1/vocabulary")
    assert r.status_code == 200
    v = r.json()
    assert v["n_attributes"] == len(ATTRIBUTES) == 47
    assert v["families"] == {f: list(a) for f, a in FAMILIES.items()}
    assert v["probed"] == [a for a in ATTRIBUTES if a in ATTRS]
    assert v["unprobed"]["mat_leather"] == "too few positives" and v["unprobed"]["cat_couch"] == "no probe"
    assert len(v["probed"]) + len(v["unprobed"]) == 47


def test_decompose(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.post("/v1/decompose", json={"query": "a wooden table, preferably not metal"})
    assert r.status_code == 200
    assert r.json() == get_decomposer("lexicon").decompose("a wooden table, preferably not metal").to_json()
    assert r.json()["weights"] == {"cat_table": 1.0, "mat_wood": 1.0} and r.json()["exclusions"] == {"mat_metal": 0.8}
    r = c.post("/v1/decompose", json={"query": "chair", "backend": "oracle"})
    assert r.status_code == 200 and r.json()["weights"] == {"cat_chair": 1.0} and r.json()["backend"] == "oracle"


@pytest.mark.parametrize(
    ("scene_id", "query", "top_k", "backend"),
    [
        ("house_000", "a wooden table, preferably not metal", 3, None),
        ("house_001", "a chair to sit on", None, "lexicon"),
        ("house_000", "chair", 5, "oracle"),
    ],
)
def test_query_equals_retrieve(
    env: dict[str, Any], scene_id: str, query: str, top_k: int | None, backend: str | None
) -> None:
    body: dict[str, Any] = {"scene_id": scene_id, "query": query, "top_k": top_k}
    if backend is not None:
        body["backend"] = backend
    r = env["client"].post("/v1/query", json=body)
    assert r.status_code == 200, r.text
    got = r.json()
    # the reference: retrieve on a freshly loaded scene with the same probes and decomposition
    scene = MemoryStore(env["root"] / "mem").load(scene_id)
    decomposition = get_decomposer(backend or "lexicon").decompose(query)
    expected = json.loads(json.dumps(retrieve(scene, ProbeSet.load(env["root"] / "probes"), decomposition, top_k=top_k).to_json()))
    assert {k: got[k] for k in expected} == expected
    assert got["query"] == query and got["top_k"] == top_k and got["decomposition"] == decomposition.to_json()
    n = len(scene.objects) if top_k is None else min(top_k, len(scene.objects))
    assert len(got["ranked"]) == n and n > 0
    scores = [o["score"] for o in got["ranked"]]
    assert scores == sorted(scores, reverse=True)
    used = set(got["weights"]) | set(got["exclusions"])
    assert all(set(o["evidence"]) == used for o in got["ranked"])


def test_query_default_top_k_is_5_and_empty_answers_carry_a_note(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.post("/v1/query", json={"scene_id": "house_000", "query": "a wooden table"})
    assert r.status_code == 200 and r.json()["top_k"] == 5 and len(r.json()["ranked"]) == 5
    r = c.post("/v1/query", json={"scene_id": "house_000", "query": "hello there"})
    assert r.status_code == 200
    assert r.json()["ranked"] == [] and "no recognised attribute" in r.json()["note"]
    r = c.post("/v1/query", json={"scene_id": "house_000", "query": "a leather couch"})  # no probe for either
    assert r.status_code == 200
    assert r.json()["ranked"] == [] and r.json()["dropped"] == ["cat_couch", "mat_leather"]
    assert "none of the query's attributes has a probe" in r.json()["note"]


def _bad_fields(r: Any) -> list[str]:
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, list) and all(d["msg"] for d in detail)
    return [str(d["loc"][-1]) for d in detail]


def test_bad_request_fields_are_422_naming_the_field(env: dict[str, Any]) -> None:
    c = env["client"]
    ok = {"scene_id": "house_000", "query": "a wooden table"}
    assert _bad_fields(c.post("/v1/query", json={**ok, "top_k": 0})) == ["top_k"]
    assert _bad_fields(c.post("/v1/query", json={**ok, "top_k": "3"})) == ["top_k"]
    assert _bad_fields(c.post("/v1/query", json={**ok, "backend": "lexicn"})) == ["backend"]
    assert _bad_fields(c.post("/v1/query", json={**ok, "topk": 3})) == ["topk"]  # extra="forbid"
    assert _bad_fields(c.post("/v1/query", json={**ok, "query": ""})) == ["query"]
    assert _bad_fields(c.post("/v1/query", json={"query": "x"})) == ["scene_id"]
    assert _bad_fields(c.post("/v1/decompose", json={"text": "x"})) == ["query", "text"]
    # a value only the engine can judge: an unknown composition for the oracle
    r = c.post("/v1/decompose", json={"query": "wooden_tabel", "backend": "oracle"})
    assert _bad_fields(r) == ["query"] and "Unknown composition" in r.json()["detail"][0]["msg"]
    r = c.post("/v1/query", json={**ok, "query": "wooden_tabel", "backend": "oracle"})
    assert _bad_fields(r) == ["query"]


def test_llm_backend_without_endpoint_is_503(env: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("FRAME_LLM_BASE_URL", "OPENAI_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    service = FrameService(env["root"] / "mem", env["root"] / "probes", progress=False)
    from frame_retrieval.service.app import build_app

    r = TestClient(build_app(service)).post("/v1/decompose", json={"query": "a table", "backend": "llm"})
    assert r.status_code == 503 and "FRAME_LLM_BASE_URL" in r.json()["detail"]


def test_bad_startup_inputs_fail_clearly(env: dict[str, Any], tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not a memory root"):
        create_app(tmp_path / "nope", env["root"] / "probes")
    with pytest.raises(FileNotFoundError, match="Probe directory"):
        create_app(env["root"] / "mem", tmp_path / "nope")
    with pytest.raises(ValueError, match="Did you mean 'lexicon'"):
        create_app(env["root"] / "mem", env["root"] / "probes", decomposer="lexicn")
    store = MemoryStore.create(tmp_path / "textmem", {})
    s = _scene("t", 2, 0)
    s.arrays = {"text": s.arrays["visual"]}  # text-only memory, visual probes
    store.save(s)
    with pytest.raises(ValueError, match="do not fit this memory"):
        create_app(tmp_path / "textmem", env["root"] / "probes")


# ------------------------------------------------------------------------------------------------ frame serve
def _cli_app() -> Any:
    import typer

    from frame_retrieval.cli import serve_cmd

    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """Test app."""

    serve_cmd.register(app)
    return app


def _run_serve(env: dict[str, Any], monkeypatch: pytest.MonkeyPatch, *extra: str) -> tuple[Any, list[Any]]:
    import uvicorn
    from typer.testing import CliRunner

    seen: list[Any] = []
    monkeypatch.setattr(uvicorn.Server, "run", lambda self, *a, **k: seen.append(self.config))
    args = ["serve", "--memory", str(env["root"] / "mem"), "--probes", str(env["root"] / "probes"), *extra]
    return CliRunner().invoke(_cli_app(), args), seen


def test_serve_binds_to_loopback_by_default(env: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    from frame_retrieval.cli import serve_cmd
    from frame_retrieval.service import DEFAULT_HOST, DEFAULT_PORT

    assert serve_cmd.DEFAULT_HOST == DEFAULT_HOST == "127.0.0.1" and serve_cmd.DEFAULT_PORT == DEFAULT_PORT
    r, seen = _run_serve(env, monkeypatch)
    assert r.exit_code == 0, r.output
    assert len(seen) == 1 and seen[0].host == "127.0.0.1" and seen[0].port == 8000
    assert "Warning" not in r.output and "2 scene(s)" in r.output
    assert seen[0].app.state.service.default_backend == "lexicon"


def test_serve_needs_a_token_when_exposed(env: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FRAME_SERVICE_TOKEN", raising=False)
    r, seen = _run_serve(env, monkeypatch, "--host", "0.0.0.0", "--port", "9123")
    assert r.exit_code != 0 and not seen
    assert "needs a token" in r.output and "--token" in r.output
    r, seen = _run_serve(env, monkeypatch, "--host", "0.0.0.0", "--port", "9123", "--backend", "oracle",
                         "--token", "s3cret")
    assert r.exit_code == 0, r.output
    assert seen[0].host == "0.0.0.0" and seen[0].port == 9123
    assert "Warning" in r.output and "every network interface" in r.output and "token required" in r.output
    assert seen[0].app.state.service.default_backend == "oracle" and seen[0].app.state.token == "s3cret"
    monkeypatch.setenv("FRAME_SERVICE_TOKEN", "from-env")
    r, seen = _run_serve(env, monkeypatch, "--host", "0.0.0.0")
    assert r.exit_code == 0, r.output
    assert seen[0].app.state.token == "from-env"


def test_serve_rejects_bad_options(env: dict[str, Any], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    r, seen = _run_serve(env, monkeypatch, "--port", "70000")
    assert r.exit_code == 2 and "--port" in r.output and not seen
    r, seen = _run_serve(env, monkeypatch, "--backend", "lexicn")
    assert r.exit_code == 2 and "Did you mean 'lexicon'" in r.output and not seen


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (
            ["--log-level", "loud"],
            "--log-level must be one of critical, error, warning, info, debug, trace; got 'loud'.",
        ),
        (["--workers", "0"], "--workers must be a positive integer; got 0."),
        (["--refresh-s", "-1"], "--refresh-s must be >= 0 seconds; got -1."),
        (["--max-batch", "0"], "--max-batch must be a positive integer; got 0."),
        (["--llm-cache-entries", "-1"], "--llm-cache-entries must be an integer >= 0; got -1."),
    ],
    ids=["log level", "workers", "refresh", "max batch", "llm cache entries"],
)
def test_serve_names_the_bad_option(
    env: dict[str, Any], monkeypatch: pytest.MonkeyPatch, extra: list[str], words: str
) -> None:
    r, seen = _run_serve(env, monkeypatch, *extra)
    assert r.exit_code == 2 and not seen
    assert f"Error: {words}" in r.output


def test_serve_reports_a_bad_memory_and_an_address_in_use(
    env: dict[str, Any], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import uvicorn
    from typer.testing import CliRunner

    r, seen = _run_serve(env, monkeypatch, "--memory", str(tmp_path / "none"))
    assert r.exit_code == 2 and not seen, r.output
    assert f"Error: '{tmp_path / 'none'}' is not a memory root" in r.output and "Point --memory at" in r.output

    def in_use(self: Any, *a: Any, **k: Any) -> None:
        raise OSError(98, "Address already in use")

    monkeypatch.setattr(uvicorn.Server, "run", in_use)
    args = ["serve", "--memory", str(env["root"] / "mem"), "--probes", str(env["root"] / "probes"), "--host", "::1"]
    r = CliRunner().invoke(_cli_app(), [*args, "--port", "8123"])
    assert r.exit_code == 2, r.output
    assert "http://[::1]:8123  (web page at /ui, API docs at /docs)" in r.output
    assert "Error: cannot listen on [::1]:8123: address already in use. Choose another --port or --host." in r.output


def test_serve_hands_its_settings_to_worker_processes(env: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    import uvicorn

    from frame_retrieval.service import server

    monkeypatch.setenv(server.SETTINGS_ENV, "")  # restored after the test
    ran: dict[str, Any] = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: ran.update(app=app, **kw))
    options = ["--workers", "2", "--refresh-s", "0.5", "--max-batch", "7", "--token", " t0k ", "--llm-model", "m"]
    r, seen = _run_serve(env, monkeypatch, *options, "--max-json-depth", "9")
    assert r.exit_code == 0, r.output
    assert not seen and ran["workers"] == 2 and ran["app"] == "frame_retrieval.service.server:worker_app"
    assert "2 scene(s)" in r.output and "token required, 2 worker(s)" in r.output
    settings = json.loads(os.environ[server.SETTINGS_ENV])
    assert settings["memory"] == str(env["root"] / "mem") and settings["probes"] == str(env["root"] / "probes")
    assert settings["backend"] == "lexicon" and settings["write_caches"] is False and settings["refresh_s"] == 0.5
    assert settings["token"] == "t0k"
    assert settings["llm_config"] == {"base_url": None, "model": "m", "timeout_s": 60.0}
    assert settings["input_limits"]["max_json_depth"] == 9 and settings["service_limits"]["max_batch"] == 7
    assert settings["service_limits"]["llm_cache_entries"] == 10_000


def test_loopback_detection() -> None:
    from frame_retrieval.service import exposure_warning, is_loopback

    assert all(is_loopback(h) for h in ("127.0.0.1", "localhost", "::1", "[::1]", "127.0.0.2"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.5", "example.org"))
    assert exposure_warning("127.0.0.1") is None and "192.168.1.5" in (exposure_warning("192.168.1.5") or "")


def test_close_scene_ids_break_ties_in_memory_order() -> None:
    # difflib.get_close_matches breaks ties by the reversed string: 'house_00' among 24 houses got 'house_020',
    # 'house_010', 'house_009'; equally close ids now come in memory order
    from types import SimpleNamespace

    fake = SimpleNamespace(_states={f"house_{i:03d}": None for i in range(24)})
    err = FrameService._unknown_scene(fake, "house_00")  # type: ignore[arg-type]
    assert err.close == ["house_000", "house_001", "house_002"]
    assert FrameService._unknown_scene(fake, "house_017x").close[0] == "house_017"  # type: ignore[arg-type]
    assert FrameService._unknown_scene(fake, "zzz").close == []  # type: ignore[arg-type]

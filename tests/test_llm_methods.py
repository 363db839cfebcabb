"""The LLM-mediated baselines (cg-llm, bbq, embodiedrag, hovsg) against a local OpenAI-compatible HTTP server.

A ``http.server`` thread imitates ``POST /v1/chat/completions``: each test sets how it answers (a fixed text per
call, or an answer computed from the prompt) and reads back every request body it received.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Callable, Iterator, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import pytest

from frame_retrieval.encoders import HashingTextEncoder, l2_normalize
from frame_retrieval.llm.client import LLMClient, LLMConfigError, LLMError, LLMHTTPError
from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.methods._llm_common import parse_indices, short_text
from frame_retrieval.methods.base import NotFittedError, TrainingData
from frame_retrieval.methods.registry import LLM_RANKING, LLM_RERANKING, get_method, get_spec

TEXT_DIM = 64
VIS_DIM = 24
LLM_METHODS = ("cg-llm", "bbq", "embodiedrag", "hovsg")
CALLS_PER_QUERY = {"cg-llm": 1, "bbq": 2, "embodiedrag": 1, "hovsg": 2}


# ---- the fake endpoint -------------------------------------------------------------------------------------------

Answer = Callable[[str, dict[str, Any]], "str | tuple[int, str]"]


class FakeServer:
    """A local chat-completions endpoint; ``answer(prompt, body)`` gives the reply text (or ``(status, body)``)."""

    def __init__(self) -> None:
        self.requests: list[dict[str, Any]] = []
        self.answer: Answer = lambda prompt, body: smart_answer(prompt)
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append(body)
                out = outer.answer(body["messages"][-1]["content"], body)
                status, payload = out if isinstance(out, tuple) else (200, None)
                if payload is None:
                    payload = json.dumps({"choices": [{"message": {"role": "assistant", "content": out}}]})
                data = payload.encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args: Any) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def prompts(self) -> list[str]:
        return [r["messages"][-1]["content"] for r in self.requests]

    def fixed(self, *answers: str) -> None:
        """Answer the i-th call of a query with ``answers[i]`` (cycling)."""
        count = {"n": 0}

        def answer(prompt: str, body: dict[str, Any]) -> str:
            a = answers[count["n"] % len(answers)]
            count["n"] += 1
            return a

        self.answer = answer


def quoted_query(prompt: str) -> str:
    m = re.search(r'"([^"]+)"', prompt)
    return m.group(1) if m else ""


def numbered(prompt: str) -> list[tuple[int, str]]:
    """The ``k. text`` lines of a prompt (1-based k), each with its indented continuation lines."""
    items: list[tuple[int, str]] = []
    for line in prompt.splitlines():
        m = re.match(r"^(\d+)\. (.*)$", line)
        if m:
            items.append((int(m.group(1)), m.group(2)))
        elif line.startswith("   ") and items:
            items[-1] = (items[-1][0], items[-1][1] + " " + line.strip())
    return items


def smart_answer(prompt: str) -> str:
    """Indices of the listed items whose text contains the query's head noun (its last word); JSON for HOV-SG step 1."""
    head = quoted_query(prompt).lower().split()[-1]
    if "Return JSON" in prompt:
        return json.dumps({"room": "any", "category": head, "attributes": []})
    hits = [k for k, text in numbered(prompt) if head in text.split("[neighbors")[0].lower()]
    return ", ".join(str(k) for k in hits) or "none"


@pytest.fixture(scope="module")
def server() -> Iterator[FakeServer]:
    s = FakeServer()
    yield s
    s.httpd.shutdown()
    s.httpd.server_close()


@pytest.fixture
def fake(server: FakeServer, monkeypatch: pytest.MonkeyPatch) -> FakeServer:
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    server.requests.clear()
    server.answer = lambda prompt, body: smart_answer(prompt)
    return server


# ---- hand-made scenes --------------------------------------------------------------------------------------------


class Tower:
    """A toy ``visual_text_encoder``: hashing bag-of-words through a fixed linear map into a 24-d visual space."""

    def __init__(self) -> None:
        self.base = HashingTextEncoder(TEXT_DIM)
        self.dim = VIS_DIM
        self.name = "test-llm-tower"
        self.W = np.random.default_rng(5).standard_normal((TEXT_DIM, VIS_DIM)).astype(np.float32)

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        return l2_normalize(self.base.encode(list(texts)) @ self.W)


def caption(kind: str, material: str, feature: str) -> str:
    return (
        f"Type: {kind}\nStyle: modern design with clean lines\nMaterials: {material} with a smooth finish\n"
        f"Features: {feature}\nAtmosphere: calm and homely\nDescriptors: sleek, sturdy, inviting"
    )


#: (object id, category, short caption, material, feature, room id)
BASE_OBJECTS = (
    ("o_chair1", "chair", "Dining chair", "oak wood", "curved backrest and four legs", "r_kitchen"),
    ("o_table", "table", "Dining table", "walnut wood", "rectangular top", "r_kitchen"),
    ("o_lamp", "table_lamp", "Table lamp", "brass metal", "pleated shade", "r_living"),
    ("o_bed", "bed", "Double bed", "fabric upholstery", "tufted headboard", "r_bed"),
    ("o_chair2", "chair", "Office chair", "black metal", "swivel base and armrests", "r_office"),
    ("o_sofa", "couch", "Three-seat sofa", "grey fabric", "deep cushions", "r_living"),
    ("o_cabinet", "cabinet", "Kitchen cabinet", "white lacquer wood", "two doors", "r_kitchen"),
    ("o_chair3", "chair", "Bedroom armchair", "velvet fabric", "wingback shape", "r_bed"),
)
ROOMS = [
    Room("r_kitchen", "kitchen"),
    Room("r_living", "living room"),
    Room("r_bed", "bedroom"),
    Room("r_office", "office"),
]
EDGES = [
    Edge("o_lamp", "on", "o_table"),
    Edge("o_chair1", "next_to", "o_table"),
    Edge("o_chair1", "next_to", "o_cabinet"),
    Edge("o_chair1", "near", "o_lamp"),
    Edge("o_chair1", "near", "o_sofa"),  # a 4th edge: only 3 neighbours may be shown
    Edge("o_sofa", "next_to", "o_lamp"),
]


def make_scene(n_extra: int = 0, extra_kind: str = "Wooden stool", scene_id: str = "hand") -> Scene:
    """The 8 objects above plus ``n_extra`` fillers (``extra_kind``), with rooms, edges and both arrays."""
    rows = list(BASE_OBJECTS) + [
        (f"o_x{k:02d}", "stool", f"{extra_kind} {k}", "pine wood", f"variant {k}", "r_living") for k in range(n_extra)
    ]
    objs = [
        ObjectNode(
            object_id=oid,
            asset_id=f"a_{oid}",
            category=cat,
            center=(0.5 * i, 1.25, 0.4),
            size=(0.5, 0.6, 0.9 + 0.01 * i),
            room=room,
            caption=caption(short, mat, feat),
            short_caption=short,
        )
        for i, (oid, cat, short, mat, feat, room) in enumerate(rows)
    ]
    caps = [o.caption for o in objs]
    text = HashingTextEncoder(TEXT_DIM)
    return Scene(
        scene_id=scene_id,
        objects=objs,
        arrays={"text": text.encode(caps), "visual": Tower().encode(caps)},
        edges=list(EDGES),
        rooms=list(ROOMS),
        meta={"text_encoder": text.name},
    )


def training(url: str | None, **kw: Any) -> TrainingData:
    res: dict[str, Any] = {"text_encoder": HashingTextEncoder(TEXT_DIM), "visual_text_encoder": Tower()}
    if url is not None:
        res["llm"] = LLMClient(url, model="fake-model", max_retries=0, timeout_s=10, **kw)
    return TrainingData(resources=res)


def fitted(name: str, server: FakeServer, **kwargs: Any) -> Any:
    return get_method(name, **kwargs).fit(training(server.url))


def text_order(scene: Scene, query: str) -> list[int]:
    """The documented fallback: descending cosine(hashing(query), text row), ties in scene order."""
    q = HashingTextEncoder(TEXT_DIM).encode([query])[0]
    t = scene.arrays["text"] / np.maximum(np.linalg.norm(scene.arrays["text"], axis=1, keepdims=True), 1e-12)
    return [int(i) for i in np.argsort(-(t @ q).astype(np.float64), kind="stable")]


def visual_order(scene: Scene, query: str) -> list[int]:
    q = Tower().encode([query])[0]
    v = scene.arrays["visual"] / np.linalg.norm(scene.arrays["visual"], axis=1, keepdims=True)
    return [int(i) for i in np.argsort(-(v @ q).astype(np.float64), kind="stable")]


def rows_of(scene: Scene, ids: Sequence[str]) -> list[int]:
    return [scene.index_of(o) for o in ids]


def check_full(scene: Scene, res: Any) -> None:
    assert sorted(res.object_ids) == sorted(scene.object_ids)
    assert len(set(res.object_ids)) == scene.n_objects
    assert np.all(np.isfinite(res.scores)) and np.all(np.diff(res.scores) < 0)
    assert res.decompose_ms > 0 and res.score_ms >= 0


def then(first: Sequence[int], *rest: Sequence[int]) -> list[int]:
    """``first`` followed by the rows of ``rest`` not seen yet (the documented ranking rule)."""
    out = list(first)
    for r in rest:
        out += [i for i in r if i not in out]
    return out


# ---- parsing -----------------------------------------------------------------------------------------------------


def test_parse_indices_ignores_junk_repeats_and_out_of_range() -> None:
    assert parse_indices("3, 1, 3, 99, chair, 2", 5) == [2, 0, 1]
    assert parse_indices("Ranking: [4, 0, -2, 2.5, 5]", 5) == [3, 4]
    assert parse_indices("1. lamp\n2. table\n7", 7, limit=2) == [0, 1]
    assert parse_indices("none of them", 5) == [] and parse_indices("", 5) == []


def test_registered_in_the_paper_groups() -> None:
    assert get_spec("cg-llm").group == get_spec("bbq").group == LLM_RANKING
    assert get_spec("embodiedrag").group == get_spec("hovsg").group == LLM_RERANKING
    assert [get_spec(n).paper_name for n in LLM_METHODS] == ["CG-LLM", "BBQ", "EmbodiedRAG", "HOV-SG"]
    for n in LLM_METHODS:
        assert "llm" in get_method(n).needs
    assert get_method("embodiedrag").needs == {"llm", "visual", "visual_text_encoder"}


def test_short_text_falls_back_to_the_type_field() -> None:
    o = ObjectNode("x", "a", "floor_lamp", caption="Type: Arc floor lamp\nStyle: retro")
    assert short_text(o) == "Arc floor lamp"
    assert short_text(ObjectNode("y", "a", "floor_lamp")) == "floor lamp"


# ---- common behaviour --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", LLM_METHODS)
def test_fit_without_endpoint_fails_clearly(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("FRAME_LLM_BASE_URL", "OPENAI_BASE_URL"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(LLMConfigError, match=f"{name}.*FRAME_LLM_BASE_URL"):
        get_method(name).fit(training(None))


@pytest.mark.parametrize("name", LLM_METHODS)
def test_fit_uses_the_environment_endpoint(name: str, fake: FakeServer, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FRAME_LLM_BASE_URL", fake.url)
    method = get_method(name).fit(training(None))
    check_full(make_scene(), method.rank(make_scene(), "a dining chair", "chair"))
    assert len(fake.requests) == CALLS_PER_QUERY[name]


@pytest.mark.parametrize("name", LLM_METHODS)
def test_rank_before_fit_raises(name: str) -> None:
    with pytest.raises(NotFittedError):
        get_method(name).rank(make_scene(), "a chair", "chair")


@pytest.mark.parametrize("name", LLM_METHODS)
def test_calls_per_query_temperature_and_full_ranking(name: str, fake: FakeServer) -> None:
    method = fitted(name, fake)
    scene = make_scene(n_extra=30)
    for q in ("a dining chair", "a sofa", "a wooden stool"):
        fake.requests.clear()
        res = method.rank(scene, q, "chair")
        check_full(scene, res)
        assert len(fake.requests) == CALLS_PER_QUERY[name]
        assert all(r["temperature"] == 0 and r["model"] == "fake-model" for r in fake.requests)
    assert method.n_calls_ == 3 * CALLS_PER_QUERY[name]


@pytest.mark.parametrize("name", LLM_METHODS)
def test_junk_answers_fall_back_deterministically(name: str, fake: FakeServer) -> None:
    fake.fixed("I am sorry, I cannot rank these objects.")
    method = fitted(name, fake)
    scene = make_scene(n_extra=4)
    a = method.rank(scene, "an office chair", "chair")
    b = method.rank(scene, "an office chair", "chair")
    check_full(scene, a)
    assert a.object_ids == b.object_ids
    assert method.n_fallbacks_ == 2 * CALLS_PER_QUERY[name]
    got = rows_of(scene, a.object_ids)
    if name in ("cg-llm", "hovsg"):
        # cg-llm: the caption-cosine order; hovsg: the filter order of the whole query as category, then that order
        assert set(got) == set(range(scene.n_objects))
    if name == "cg-llm":
        assert got == text_order(scene, "an office chair")
    if name == "embodiedrag":
        assert got == visual_order(scene, "an office chair")
    if name == "bbq":
        assert got == text_order(scene, "an office chair")


@pytest.mark.parametrize("name", LLM_METHODS)
def test_server_errors_fall_back_but_auth_errors_raise(name: str, fake: FakeServer) -> None:
    method = fitted(name, fake)
    scene = make_scene()
    fake.answer = lambda prompt, body: (500, '{"error": "overloaded"}')
    check_full(scene, method.rank(scene, "a chair", "chair"))
    fake.answer = lambda prompt, body: (401, '{"error": "bad key"}')
    with pytest.raises(LLMHTTPError, match="401"):
        method.rank(scene, "a chair", "chair")


def test_empty_scene_makes_no_call(fake: FakeServer) -> None:
    method = fitted("cg-llm", fake)
    empty = Scene("empty", arrays={"text": np.zeros((0, TEXT_DIM), np.float32)})
    res = method.rank(empty, "a chair", "chair")
    assert res.object_ids == [] and fake.requests == []


# ---- CG-LLM ------------------------------------------------------------------------------------------------------


def test_cg_llm_prompt_has_short_captions_neighbours_and_top_20(fake: FakeServer) -> None:
    scene = make_scene(n_extra=16)  # 24 objects
    fitted("cg-llm", fake).rank(scene, "a dining chair", "chair")
    (req,) = fake.requests
    assert req["max_tokens"] == 200
    prompt = req["messages"][-1]["content"]
    assert "24 objects" in prompt and "Give the 20 object indices" in prompt
    assert "1-based" in prompt and '"a dining chair"' in prompt
    lines = dict(numbered(prompt))
    assert len(lines) == 24
    assert lines[1] == "Dining chair  [neighbors: next to a Dining table; next to a Kitchen cabinet; near a Table lamp]"
    assert lines[3] == "Table lamp  [neighbors: on a Dining table]"
    assert lines[2] == "Dining table"  # no outgoing edge: no neighbour list
    assert "Three-seat sofa" not in lines[1]  # only 3 of o_chair1's 4 neighbours
    assert "Materials" not in prompt and "oak wood" not in prompt  # short captions only


def test_cg_llm_honours_the_llm_order_then_caption_cosine(fake: FakeServer) -> None:
    fake.fixed("5, 1, 5, 42, chair, 8")
    scene = make_scene(n_extra=4)
    res = fitted("cg-llm", fake).rank(scene, "a chair", "chair")
    assert rows_of(scene, res.object_ids) == then([4, 0, 7], text_order(scene, "a chair"))


def test_cg_llm_keeps_at_most_top_k(fake: FakeServer) -> None:
    fake.fixed(", ".join(str(k) for k in range(30, 0, -1)))
    scene = make_scene(n_extra=22)  # 30 objects
    res = fitted("cg-llm", fake).rank(scene, "a chair", "chair")
    assert rows_of(scene, res.object_ids)[:20] == list(range(29, 9, -1))
    assert rows_of(scene, res.object_ids)[20:] == [i for i in text_order(scene, "a chair") if i < 10]


# ---- BBQ ---------------------------------------------------------------------------------------------------------


def test_bbq_two_stage_prompts(fake: FakeServer) -> None:
    fake.fixed("5, 2, 1", "2, 3, 1")
    scene = make_scene(n_extra=20)
    fitted("bbq", fake).rank(scene, "a dining table", "table")
    s1, s2 = fake.requests
    assert (s1["max_tokens"], s2["max_tokens"]) == (150, 300)
    p1, p2 = (r["messages"][-1]["content"] for r in (s1, s2))
    assert "up to 15" in p1 and len(numbered(p1)) == 28 and "Materials" not in p1
    assert dict(numbered(p1))[1] == "Dining chair"
    items = numbered(p2)
    assert [k for k, _ in items] == [1, 2, 3]
    assert items[0][1].startswith("Type: Office chair | Style:")  # the full caption, fields on one line
    assert "black metal" in items[0][1]
    assert "Position: (2.00, 1.25, 0.40) / extent (0.50, 0.60, 0.94)" in items[0][1]
    assert "Edges: none" in items[0][1]
    assert "Edges: next to a Dining table; next to a Kitchen cabinet; near a Table lamp" in items[2][1]
    assert "Rank all 3 candidates" in p2 and '"a dining table"' in p2


def test_bbq_ranking_stage2_then_stage1_then_fallback(fake: FakeServer) -> None:
    fake.fixed("5, 2, 7, 5, 0", "2")
    scene = make_scene(n_extra=6)
    res = fitted("bbq", fake).rank(scene, "a wooden table", "table")
    assert rows_of(scene, res.object_ids) == then([1], [4, 6], text_order(scene, "a wooden table"))


def test_bbq_keeps_at_most_15(fake: FakeServer) -> None:
    fake.fixed(", ".join(str(k) for k in range(1, 26)), "junk")
    scene = make_scene(n_extra=20)
    res = fitted("bbq", fake).rank(scene, "a stool", "stool")
    assert len(numbered(fake.prompts()[1])) == 15
    assert rows_of(scene, res.object_ids)[:15] == list(range(15))  # stage-2 junk: stage-1 order


def test_bbq_bad_stage1_reranks_the_cosine_top_15(fake: FakeServer) -> None:
    fake.fixed("no idea", "1")
    scene = make_scene(n_extra=20)
    res = fitted("bbq", fake).rank(scene, "a wooden stool", "stool")
    order = text_order(scene, "a wooden stool")
    assert len(fake.requests) == 2 and len(numbered(fake.prompts()[1])) == 15
    assert rows_of(scene, res.object_ids) == order


# ---- EmbodiedRAG -------------------------------------------------------------------------------------------------


def test_embodiedrag_prompt_has_visual_top_20_and_subgraphs(fake: FakeServer) -> None:
    scene = make_scene(n_extra=22)
    fitted("embodiedrag", fake).rank(scene, "a dining chair", "chair")
    (req,) = fake.requests
    assert req["max_tokens"] == 200
    prompt = req["messages"][-1]["content"]
    items = numbered(prompt)
    top = visual_order(scene, "a dining chair")[:20]
    assert len(items) == 20 and "Rank all 20 candidates" in prompt
    for (_, text), row in zip(items, top, strict=True):
        assert text.startswith(f"Type: {scene.objects[row].short_caption} | Style:")
    if 0 in top:  # o_chair1: 3 of its 4 neighbours, without an article
        text = items[top.index(0)][1]
        assert "Local subgraph: next to Dining table; next to Kitchen cabinet; near Table lamp" in text


def test_embodiedrag_honours_the_llm_order(fake: FakeServer) -> None:
    fake.fixed("3, 3, 1, 0, 77")
    scene = make_scene(n_extra=4)
    res = fitted("embodiedrag", fake, top_k=5).rank(scene, "a sofa", "couch")
    vis = visual_order(scene, "a sofa")
    assert len(numbered(fake.prompts()[0])) == 5
    assert rows_of(scene, res.object_ids) == then([vis[2], vis[0]], vis)


# ---- HOV-SG ------------------------------------------------------------------------------------------------------


def test_hovsg_prompts_and_room_category_filter(fake: FakeServer) -> None:
    fake.fixed('```json\n{"room": "bedroom", "category": "chair", "attributes": ["velvet", "soft"]}\n```', "1")
    scene = make_scene(n_extra=3)
    res = fitted("hovsg", fake).rank(scene, "a soft velvet chair", "chair")
    d, r = fake.requests
    assert (d["max_tokens"], r["max_tokens"]) == (100, 250)
    p1, p2 = fake.prompts()
    assert '"a soft velvet chair"' in p1 and "JSON" in p1 and "living_room" in p1 and '"any"' in p1
    assert "room=bedroom, category=chair, attributes=velvet, soft" in p2
    items = numbered(p2)
    assert (
        len(items) == 1 and items[0][1].startswith("Type: Bedroom armchair | Style:") and "velvet fabric" in items[0][1]
    )
    assert rows_of(scene, res.object_ids) == then([7], text_order(scene, "a soft velvet chair"))


def test_hovsg_room_without_objects_is_dropped_and_top_30(fake: FakeServer) -> None:
    fake.fixed('{"room": "garage", "category": "stool", "attributes": []}', "2, 1")
    scene = make_scene(n_extra=34)
    res = fitted("hovsg", fake).rank(scene, "a wooden stool", "stool")
    items = numbered(fake.prompts()[1])
    assert len(items) == 30 and all("Wooden stool" in t for _, t in items)
    got = rows_of(scene, res.object_ids)
    stools = [i for i in range(scene.n_objects) if scene.objects[i].category == "stool"]
    assert set(got[:30]) <= set(stools) and set(got[:34]) == set(stools)


def test_hovsg_room_filter_uses_room_types(fake: FakeServer) -> None:
    fake.fixed('{"room": "living_room", "category": "sofa", "attributes": []}', "junk")
    scene = make_scene(n_extra=2)
    res = fitted("hovsg", fake).rank(scene, "a sofa", "couch")
    items = numbered(fake.prompts()[1])
    # "living room" matches living_room; "sofa" is in one short caption: that object alone is the candidate
    assert [t.split(" | Style:")[0] for _, t in items] == ["Type: Three-seat sofa"]
    assert rows_of(scene, res.object_ids)[0] == 5


def test_hovsg_unmatched_category_keeps_the_room_and_cosine(fake: FakeServer) -> None:
    fake.fixed('{"room": "kitchen", "category": "seat", "attributes": []}', "3")
    scene = make_scene()
    res = fitted("hovsg", fake).rank(scene, "a seat", "chair")
    items = numbered(fake.prompts()[1])
    names = [t.split(" | Style:")[0].removeprefix("Type: ") for _, t in items]
    assert set(names) == {"Dining chair", "Dining table", "Kitchen cabinet"}
    assert scene.objects[scene.index_of(res.object_ids[0])].short_caption == names[2]


def test_hovsg_bad_decomposition_falls_back_and_still_reranks(fake: FakeServer) -> None:
    fake.fixed("{not json", "1")
    method = fitted("hovsg", fake)
    scene = make_scene()
    method.rank(scene, "a double bed", "bed")
    assert len(fake.requests) == 2 and method.n_fallbacks_ == 1
    assert "room=any, category=a double bed" in fake.prompts()[1]


def test_unreachable_endpoint_raises() -> None:
    import socket

    with socket.socket() as s:  # a free port with nothing listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    method = get_method("cg-llm").fit(training(f"http://127.0.0.1:{port}/v1"))
    with pytest.raises(LLMError, match="Cannot reach"):
        method.rank(make_scene(), "a chair", "chair")

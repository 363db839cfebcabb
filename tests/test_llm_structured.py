"""Structured output in the LLM client (``response_format`` ``json_schema``), against the scripted local server of
tests/test_llm.py: the request carries the schema, answers outside it are asked for again, then refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tests._llm_fake import ENV_VARS, FakeServer, Reply

from frame_retrieval.llm import LLMClient
from frame_retrieval.llm.client import LLMResponseError, schema_errors
from frame_retrieval.queries import get_decomposer
from frame_retrieval.queries.llm_backend import DECOMPOSITION_SCHEMA

SCHEMA = {
    "type": "object",
    "properties": {"name": {"type": "string"}, "count": {"type": "integer", "minimum": 0},
                   "tags": {"type": "array", "items": {"type": "string", "enum": ["a", "b"]}}},
    "required": ["name", "count"],
    "additionalProperties": False,
}


@pytest.fixture(autouse=True)
def _clean(monkeypatch: pytest.MonkeyPatch) -> None:
    for v in ENV_VARS:
        monkeypatch.delenv(v, raising=False)
    monkeypatch.delenv("FRAME_LLM_STRUCTURED", raising=False)


def _client(server: FakeServer, tmp_path: Path | None = None) -> LLMClient:
    return LLMClient(base_url=server.url, model="m", cache_dir=tmp_path, backoff_s=0.01, timeout_s=5.0)


def test_schema_errors_hand_checked() -> None:
    assert schema_errors({"name": "x", "count": 2, "tags": ["a"]}, SCHEMA) == []
    assert schema_errors({"name": "x"}, SCHEMA) == ["$: missing required key 'count'"]
    assert schema_errors({"name": 1, "count": -1, "extra": 0}, SCHEMA) == [
        "$.name: expected string, got int", "$.count: -1 is below the minimum 0", "$: unexpected key 'extra'"]
    assert schema_errors({"name": "x", "count": True}, SCHEMA) == ["$.count: expected integer, got bool"]
    assert schema_errors({"name": "x", "count": 1, "tags": ["c"]}, SCHEMA) == [
        "$.tags[0]: 'c' is not one of the allowed values"]
    assert schema_errors([1], SCHEMA) == ["$: expected object, got list"]


def test_request_carries_the_schema_and_a_valid_answer_is_returned(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply('{"name": "chair", "count": 2}'))
    client = _client(server, tmp_path)
    assert client.chat_json([{"role": "user", "content": "q"}], schema=SCHEMA, schema_name="thing") == {
        "name": "chair", "count": 2}
    assert server.requests[0]["response_format"] == {
        "type": "json_schema", "json_schema": {"name": "thing", "schema": SCHEMA, "strict": True}}
    # cached under the structured request: a second call does not reach the server
    assert client.chat_json([{"role": "user", "content": "q"}], schema=SCHEMA, schema_name="thing")["count"] == 2
    assert len(server.requests) == 1 and client.stats.cache_hits == 1


def test_answer_outside_the_schema_is_asked_again_then_refused(server: FakeServer) -> None:
    server.script(Reply('{"name": "chair"}'), Reply('{"name": "chair", "count": 1}'))
    assert _client(server).chat_json([{"role": "user", "content": "q"}], schema=SCHEMA)["count"] == 1
    assert len(server.requests) == 2
    server.requests.clear()
    server.script(Reply('{"name": 5, "count": 1}'))
    with pytest.raises(LLMResponseError, match=r"did not answer in the requested schema 'answer' 2 time\(s\).*"
                                               r"\$\.name: expected string"):
        _client(server).chat_json([{"role": "user", "content": "q"}], schema=SCHEMA)
    assert len(server.requests) == 2


def test_structured_decomposer(server: FakeServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    good = json.dumps({"weights": {"cat_table": 1.0, "mat_wood": 0.8}, "rationale": "wooden table"})
    server.script(Reply(good))
    dec = get_decomposer("llm", base_url=server.url, model="m", cache_dir=False, backoff_s=0.01, structured=True)
    assert dec.decompose("a wooden table").weights == {"cat_table": 1.0, "mat_wood": 0.8}
    rf = server.requests[0]["response_format"]
    assert rf["type"] == "json_schema" and rf["json_schema"]["schema"] == DECOMPOSITION_SCHEMA
    assert rf["json_schema"]["strict"] is False  # optional attribute keys
    # a weight that is not a number breaks the schema: asked again (one above 1 is clipped, the next test)
    server.requests.clear()
    server.script(Reply(json.dumps({"weights": {"cat_table": "high"}})), Reply(good))
    assert dec.decompose("a wooden table ").weights["cat_table"] == 1.0
    assert len(server.requests) == 2
    # the environment switch; off by default (plain json_object, as before)
    server.requests.clear()
    server.script(Reply(good))
    get_decomposer("llm", base_url=server.url, model="m", cache_dir=False).decompose("a table")
    assert server.requests[0]["response_format"] == {"type": "json_object"}
    monkeypatch.setenv("FRAME_LLM_STRUCTURED", "1")
    server.requests.clear()
    get_decomposer("llm", base_url=server.url, model="m", cache_dir=False).decompose("a chair")
    assert server.requests[0]["response_format"]["type"] == "json_schema"


def test_decomposer_accepts_out_of_range_weights_and_clips_them(server: FakeServer, tmp_path: Path) -> None:
    """llama.cpp's grammars keep keys and types but not numeric bounds: a weight of 3 is a usable answer, clipped."""
    server.script(Reply(json.dumps({"weights": {"cat_chair": 3, "mat_wood": 0.5}, "exclusions": {"mat_metal": 2}})))
    dec = get_decomposer("llm", base_url=server.url, model="m", cache_dir=False, structured=True, backoff_s=0.01)
    d = dec.decompose("a wooden chair, not metal")
    assert d.weights == {"cat_chair": 1.0, "mat_wood": 0.5} and d.exclusions == {"mat_metal": 1.0}
    assert len(server.requests) == 1  # accepted on the first answer, not asked again
    sent = server.requests[0]["response_format"]["json_schema"]["schema"]
    assert sent["properties"]["weights"]["properties"]["cat_chair"]["maximum"] == 1  # the request keeps the bounds

"""The LLM client and the ``llm`` decomposer against a local OpenAI-compatible server started by the test."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from tests._llm_fake import ENV_VARS, FakeServer, Reply, completion_body
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.llm import (
    JsonCache,
    LLMClient,
    LLMConfigError,
    LLMHTTPError,
    LLMResponseError,
    LLMTimeoutError,
    parse_json_object,
    stable_hash,
)
from frame_retrieval.queries import NOTE_NOTHING_RECOGNISED, get_decomposer
from frame_retrieval.queries.llm_backend import PROMPT_HASH, build_messages, project_answer


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for v in ENV_VARS:
        monkeypatch.delenv(v, raising=False)


def _decomposer(server: FakeServer, tmp_path: Path, **kw: Any) -> Any:
    cfg: dict[str, Any] = {"base_url": server.url, "model": "test-model", "cache_dir": tmp_path / "cache",
                           "backoff_s": 0.01, "timeout_s": 5.0}
    cfg.update(kw)
    return get_decomposer("llm", **cfg)


GOOD = json.dumps({"weights": {"cat_table": 1.0, "mat_wood": 0.8}, "rationale": "wooden table"})


# --- the decomposer ------------------------------------------------------------------------------------------------
def test_good_answer_and_request_shape(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(GOOD))
    dec = _decomposer(server, tmp_path, api_key="sk-test")
    d = dec.decompose("a wooden table")
    assert d.weights == {"cat_table": 1.0, "mat_wood": 0.8}
    assert d.exclusions == {} and d.unknown == [] and d.backend == "llm" and d.note == ""
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions"
    assert req["model"] == "test-model" and req["temperature"] == 0
    assert req["response_format"] == {"type": "json_object"}
    user = req["messages"][-1]["content"]
    assert '"a wooden table"' in user and "super_bathroom_fixtures" in user and "roughness_metallic" in user
    assert server.headers[0].get("Authorization") == "Bearer sk-test"
    assert dec.client.stats.calls == 1 and dec.client.stats.latencies_s[0] > 0


def test_out_of_vocabulary_and_non_numeric(server: FakeServer, tmp_path: Path) -> None:
    answer = {"weights": {"cat_table": 1.0, "roughness_metallic": 1.0, "cat_bathroom_fixtures": 0.7, "mat_wood": "high",
                          "size_large": 1.7, "metallic": -0.2, "mat_metal": True, "size_tall": 0.0},
              "exclusions": {"mat_leather": 1.0, "mat_plastic": 1.0}}
    server.script(Reply(json.dumps(answer)))
    d = _decomposer(server, tmp_path).decompose("q")
    assert d.weights == {"cat_table": 1.0, "size_large": 1.0}  # clipped; zero/negative omitted
    assert d.exclusions == {"mat_leather": 1.0}
    assert d.unknown == ["roughness_metallic", "cat_bathroom_fixtures", "mat_plastic"]
    assert "non-numeric weights value for mat_wood" in d.note and "mat_metal" in d.note


def test_empty_answer_note(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(json.dumps({"weights": {}, "rationale": "nothing"})))
    d = _decomposer(server, tmp_path).decompose("hello")
    assert d.weights == {} and d.note.startswith(NOTE_NOTHING_RECOGNISED)


def test_malformed_json_retried_once_then_error(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply("this is not json"), Reply(GOOD))
    d = _decomposer(server, tmp_path).decompose("a wooden table")
    assert d.weights == {"cat_table": 1.0, "mat_wood": 0.8} and len(server.requests) == 2

    server.requests.clear()
    server.script(Reply("nope {"))
    with pytest.raises(LLMResponseError, match="malformed JSON 2 time"):
        _decomposer(server, tmp_path).decompose("another query")
    assert len(server.requests) == 2


def test_timeout(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(GOOD, delay_s=1.0))
    dec = _decomposer(server, tmp_path, timeout_s=0.2, max_retries=1)
    with pytest.raises(LLMTimeoutError, match=r"within 0.2s \(2 attempt"):
        dec.decompose("a wooden table")
    assert len(server.requests) == 2


def test_500_then_success(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(status=500), Reply(status=429), Reply(GOOD))
    dec = _decomposer(server, tmp_path, max_retries=3)
    assert dec.decompose("a wooden table").weights == {"cat_table": 1.0, "mat_wood": 0.8}
    assert len(server.requests) == 3 and dec.client.stats.retries == 2


def test_http_error_not_retried(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(status=401))
    with pytest.raises(LLMHTTPError, match=r"HTTP 401.*API key") as info:
        _decomposer(server, tmp_path).decompose("x")
    assert info.value.status == 401 and len(server.requests) == 1


def test_500_exhausts_retries(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(status=503))
    with pytest.raises(LLMHTTPError, match="HTTP 503 after 3 attempt"):
        _decomposer(server, tmp_path, max_retries=2).decompose("x")
    assert len(server.requests) == 3


def test_cache(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(GOOD))
    dec = _decomposer(server, tmp_path)
    first = dec.decompose("a wooden table")
    dec2 = _decomposer(server, tmp_path)  # a fresh decomposer on the same cache
    second = dec2.decompose("a wooden table")
    assert first == second and len(server.requests) == 1 and dec2.cache_hits == 1
    # the key is model + prompt hash + query: another model or query misses
    key = stable_hash({"model": "test-model", "prompt": PROMPT_HASH, "query": "a wooden table"})
    entry = JsonCache(tmp_path / "cache", "decompose").get(key)
    assert entry is not None and entry["query"] == "a wooden table" and entry["prompt_hash"] == PROMPT_HASH
    _decomposer(server, tmp_path, model="other-model").decompose("a wooden table")
    assert len(server.requests) == 2
    # malformed answers are never cached
    server.script(Reply("bad"))
    with pytest.raises(LLMResponseError):
        dec.decompose("q2")
    assert not list((tmp_path / "cache").rglob(".tmp-*"))


def test_cache_disabled(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(GOOD))
    dec = _decomposer(server, tmp_path, cache_dir=False)
    dec.decompose("a")
    dec.decompose("a")
    assert len(server.requests) == 2 and not (tmp_path / "cache").exists()


def test_missing_config_error() -> None:
    with pytest.raises(LLMConfigError, match=r"FRAME_LLM_BASE_URL.*--llm-base-url"):
        get_decomposer("llm")
    with pytest.raises(LLMConfigError, match="http"):
        LLMClient("localhost:8000")


def test_env_config(server: FakeServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_BASE_URL", server.url)
    monkeypatch.setenv("FRAME_LLM_MODEL", "env-model")
    monkeypatch.setenv("OPENAI_API_KEY", "sk-env")
    server.script(Reply(GOOD))
    dec = get_decomposer("llm", cache_dir=False)
    dec.decompose("x")
    assert server.requests[0]["model"] == "env-model"
    assert server.headers[0]["Authorization"] == "Bearer sk-env"


# --- the client, directly ------------------------------------------------------------------------------------------
def test_client_chat_text_and_cache(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply("hello world"))
    c = LLMClient(server.url, model="m", cache_dir=tmp_path, backoff_s=0.01)
    msgs = [{"role": "user", "content": "hi"}]
    assert c.chat_text(msgs) == "hello world"
    assert c.chat_text(msgs) == "hello world"
    assert len(server.requests) == 1 and c.stats.cache_hits == 1 and c.last_response is not None
    assert c.last_response.cached and "response_format" not in server.requests[0]


def test_client_chat_json_and_non_openai_body(server: FakeServer) -> None:
    server.script(Reply("```json\n{\"a\": 1}\n```"))
    c = LLMClient(server.url + "/chat/completions", model="m", backoff_s=0.01)
    assert c.chat_json([{"role": "user", "content": "x"}]) == {"a": 1}
    assert server.requests[0]["path"] == "/v1/chat/completions"
    server.script(Reply(raw_body=b"<html>not an api</html>"))
    with pytest.raises(LLMResponseError, match="not JSON"):
        c.chat_json([{"role": "user", "content": "x"}])
    server.script(Reply(raw_body=b'{"foo": 1}'))
    with pytest.raises(LLMResponseError, match="choices"):
        c.chat_text([{"role": "user", "content": "x"}])


def test_client_unreachable() -> None:
    c = LLMClient("http://127.0.0.1:9/v1", model="m", max_retries=0, timeout_s=1.0)
    with pytest.raises(Exception, match=r"127\.0\.0\.1:9"):
        c.chat_text([{"role": "user", "content": "x"}])


def test_parse_json_object() -> None:
    assert parse_json_object('{"w": 1}') == {"w": 1}
    assert parse_json_object('Sure! {"w": 1} done') == {"w": 1}
    assert parse_json_object("[1, 2]") is None
    assert parse_json_object("nope") is None


def test_project_answer_flat_and_prompt() -> None:
    d = project_answer({"cat_chair": 1, "rationale": "x"})
    assert d.weights == {"cat_chair": 1.0}
    msgs = build_messages('a "quoted" chair')
    assert [m["role"] for m in msgs] == ["system", "user"] and "a 'quoted' chair" in msgs[1]["content"]


# --- CLI -----------------------------------------------------------------------------------------------------------
def test_cli_llm(server: FakeServer, tmp_path: Path) -> None:
    server.script(Reply(GOOD))
    runner = CliRunner()
    res = runner.invoke(app, ["decompose", "a wooden table", "--backend", "llm", "--json", "--llm-base-url", server.url,
                              "--llm-model", "cli-model", "--llm-cache-dir", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["weights"] == {"cat_table": 1.0, "mat_wood": 0.8}
    assert server.requests[0]["model"] == "cli-model"
    res = runner.invoke(app, ["decompose", "a wooden table", "--backend", "llm"])
    assert res.exit_code == 2 and "FRAME_LLM_BASE_URL" in res.output


def test_client_sums_the_servers_token_usage(server: FakeServer, tmp_path: Path) -> None:
    def with_usage(prompt: Any, completion: Any) -> bytes:
        body = json.loads(completion_body("ok"))
        body["usage"] = {"prompt_tokens": prompt, "completion_tokens": completion}
        return json.dumps(body).encode()

    server.script(Reply(raw_body=with_usage(120, 7)), Reply(raw_body=with_usage(30, 3)),
                  Reply(raw_body=with_usage("many", -1)))
    client = LLMClient(server.url, model="m", cache_dir=tmp_path / "c", backoff_s=0.01)
    msgs = [{"role": "user", "content": "one"}]
    assert client.chat_text(msgs) == "ok"
    assert client.chat_text(msgs) == "ok"  # a cache hit: no server call, no tokens counted
    assert client.chat_text([{"role": "user", "content": "two"}]) == "ok"
    assert client.chat_text([{"role": "user", "content": "three"}]) == "ok"  # unusable counts add nothing
    assert (client.stats.calls, client.stats.cache_hits) == (3, 1)
    assert (client.stats.prompt_tokens, client.stats.completion_tokens) == (150, 10)


def test_schema_style_falls_back_when_the_server_rejects_json_schema(server: FakeServer, tmp_path: Path) -> None:
    """llama-cpp-python's server takes a schema only as ``{"type": "json_object", "schema": ...}`` and rejects
    OpenAI's ``json_schema`` by name: the client switches once and keeps the other form."""
    schema = {"type": "object", "properties": {"n": {"type": "integer"}}, "required": ["n"]}
    rejected = json.dumps({"error": {"message": "Input should be 'text' or 'json_object'; input: 'json_schema'"}})
    server.script(Reply(status=400, raw_body=rejected.encode()), Reply('{"n": 1}'), Reply('{"n": 2}'))
    client = LLMClient(server.url, model="m", backoff_s=0.01, max_retries=0)
    assert client.chat_json([{"role": "user", "content": "one"}], schema=schema) == {"n": 1}
    assert client.chat_json([{"role": "user", "content": "two"}], schema=schema) == {"n": 2}
    formats = [r["response_format"] for r in server.requests]
    assert formats[0]["type"] == "json_schema" and formats[0]["json_schema"]["schema"] == schema
    assert formats[1] == formats[2] == {"type": "json_object", "schema": schema}
    assert client.schema_style == "json_object"


def test_schema_style_is_fixed_when_named(server: FakeServer, monkeypatch: pytest.MonkeyPatch) -> None:
    schema = {"type": "object", "properties": {"n": {"type": "integer"}}, "required": ["n"]}
    server.script(Reply(status=400, raw_body=b'{"error": {"message": "json_schema not supported"}}'))
    strict = LLMClient(server.url, model="m", max_retries=0, schema_style="json_schema")
    with pytest.raises(LLMHTTPError, match="HTTP 400"):
        strict.chat_json([{"role": "user", "content": "x"}], schema=schema)
    monkeypatch.setenv("FRAME_LLM_BASE_URL", server.url)
    monkeypatch.setenv("FRAME_LLM_SCHEMA_STYLE", "json_object")
    assert LLMClient.from_config().schema_style == "json_object"
    with pytest.raises(LLMConfigError, match="schema_style must be one of"):
        LLMClient(server.url, schema_style="grammar")

"""A minimal OpenAI-compatible chat client on the standard library only (``urllib.request``).

``POST {base_url}/chat/completions`` with ``{"model", "messages", "temperature", "max_tokens"[, "response_format"]}``;
``response_format`` is ``{"type": "json_object"}`` for JSON answers, or ``{"type": "json_schema", "json_schema":
{"name", "schema", "strict": true}}`` for structured output (OpenAI and llama.cpp's server both take it; llama.cpp
turns the schema into a grammar, so even a small local model answers in the schema);
retries with exponential backoff on HTTP 429 and 5xx, timeouts and connection errors; clear errors otherwise;
optional on-disk cache of answers keyed by the request; latency of every call recorded. The decomposer and the
LLM baselines share it.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
import urllib.error
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from frame_retrieval.llm.cache import JsonCache, default_cache_dir, stable_hash

logger = logging.getLogger(__name__)

#: How a JSON schema travels in ``response_format`` (see :class:`LLMClient`).
SCHEMA_STYLES = ("auto", "json_schema", "json_object")
DEFAULT_MODEL = "gpt-4o-mini"  # the paper's decomposition model (appendix A)
ENV_BASE_URL = ("FRAME_LLM_BASE_URL", "OPENAI_BASE_URL")
ENV_MODEL = ("FRAME_LLM_MODEL",)
ENV_API_KEY = ("FRAME_LLM_API_KEY", "OPENAI_API_KEY")
_RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504, 520, 522, 524, 529})


class LLMError(RuntimeError):
    """Any failure talking to the LLM endpoint."""


class LLMConfigError(LLMError):
    """No endpoint (or an invalid one) is configured."""


class LLMHTTPError(LLMError):
    """The endpoint answered with an HTTP error status."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


class LLMTimeoutError(LLMError):
    """The endpoint did not answer in time (after all retries)."""


class LLMResponseError(LLMError):
    """The endpoint answered, but not with what was asked for (no content, malformed JSON, ...)."""


def _count(value: Any) -> int:
    """A token count from a server's ``usage`` block (0 when absent or not a non-negative integer)."""
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else 0


def _env(names: tuple[str, ...]) -> str | None:
    for n in names:
        v = os.environ.get(n)
        if v:
            return v
    return None


@dataclass
class LLMResponse:
    """One chat completion: the message text, the raw JSON body, latency, and whether it came from the cache."""

    text: str
    raw: dict[str, Any]
    latency_s: float
    cached: bool = False
    attempts: int = 1


@dataclass
class LLMStats:
    """Counters over a client's lifetime; tokens are the servers' ``usage`` figures of the answered (uncached) calls."""

    calls: int = 0
    cache_hits: int = 0
    retries: int = 0
    latencies_s: list[float] = field(default_factory=list)
    prompt_tokens: int = 0
    completion_tokens: int = 0


class LLMClient:
    """An OpenAI-compatible chat-completions client.

    Args:
        base_url: e.g. ``"https://api.openai.com/v1"`` or ``"http://localhost:8000/v1"``; ``/chat/completions`` is
            appended (a URL already ending in it is used as is).
        model: the model name sent with every request.
        api_key: sent as ``Authorization: Bearer <key>`` when given (local servers often need none).
        timeout_s: per-attempt socket timeout in seconds.
        max_retries: extra attempts after the first on 429/5xx/timeouts/connection errors.
        cache_dir: where to cache answers (None: no cache). See :meth:`from_config` for the default location.
        backoff_s: first retry delay; doubles each retry (a ``Retry-After`` header, capped at 30 s, wins).
        schema_style: how a JSON schema is sent: ``"json_schema"`` (OpenAI's ``{"type": "json_schema",
            "json_schema": {...}}``, also llama.cpp's C++ server), ``"json_object"`` (``{"type": "json_object",
            "schema": {...}}``, what llama-cpp-python's server takes), or ``"auto"`` (default; the environment's
            ``FRAME_LLM_SCHEMA_STYLE`` in :meth:`from_config`): OpenAI's form first, and the other one for the rest of
            the client's life when a server rejects it by name.
    """

    def __init__(
        self,
        base_url: str,
        model: str = DEFAULT_MODEL,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        cache_dir: str | os.PathLike[str] | None = None,
        backoff_s: float = 1.0,
        schema_style: str = "auto",
    ) -> None:
        if schema_style not in SCHEMA_STYLES:
            raise LLMConfigError(f"schema_style must be one of {', '.join(SCHEMA_STYLES)}; got {schema_style!r}.")
        self.schema_style = schema_style
        if not base_url or not str(base_url).startswith(("http://", "https://")):
            raise LLMConfigError(
                f"LLM base URL must start with http:// or https://; got {base_url!r}. "
                "Set FRAME_LLM_BASE_URL (e.g. https://api.openai.com/v1) or pass --llm-base-url."
            )
        if not model:
            raise LLMConfigError("LLM model name is empty. Set FRAME_LLM_MODEL or pass --llm-model.")
        if timeout_s <= 0:
            raise LLMConfigError(f"timeout_s must be > 0; got {timeout_s!r}.")
        if max_retries < 0:
            raise LLMConfigError(f"max_retries must be >= 0; got {max_retries!r}.")
        url = str(base_url).rstrip("/")
        self.url = url if url.endswith("/chat/completions") else url + "/chat/completions"
        self.base_url = str(base_url)
        self.model = model
        self.api_key = api_key
        self.timeout_s = float(timeout_s)
        self.max_retries = int(max_retries)
        self.backoff_s = float(backoff_s)
        self.cache = JsonCache(cache_dir, "chat") if cache_dir is not None else None
        self.stats = LLMStats()
        self.last_response: LLMResponse | None = None

    @classmethod
    def from_config(
        cls,
        base_url: str | None = None,
        model: str | None = None,
        api_key: str | None = None,
        timeout_s: float = 60.0,
        max_retries: int = 3,
        cache_dir: str | os.PathLike[str] | bool | None = False,
        backoff_s: float = 1.0,
    ) -> LLMClient:
        """Build a client from arguments, falling back to the environment.

        ``base_url``: ``FRAME_LLM_BASE_URL`` or ``OPENAI_BASE_URL``; ``model``: ``FRAME_LLM_MODEL`` (default
        ``gpt-4o-mini``); ``api_key``: ``FRAME_LLM_API_KEY`` or ``OPENAI_API_KEY``. ``cache_dir``: a path, True for
        :func:`frame_retrieval.llm.cache.default_cache_dir`, False/None for no cache.

        Raises:
            LLMConfigError: when no base URL is configured anywhere.
        """
        base = base_url or _env(ENV_BASE_URL)
        if not base:
            raise LLMConfigError(
                "No LLM endpoint is configured. Set FRAME_LLM_BASE_URL (any OpenAI-compatible server, e.g. "
                "https://api.openai.com/v1 or http://localhost:8000/v1; OPENAI_BASE_URL also works) or pass "
                "--llm-base-url; put the key in FRAME_LLM_API_KEY or OPENAI_API_KEY if the server needs one. "
                "The lexicon backend (--backend lexicon) needs no endpoint."
            )
        cdir: str | os.PathLike[str] | None
        cdir = default_cache_dir() if cache_dir is True else (None if cache_dir in (False, None) else cache_dir)
        return cls(
            base_url=base,
            model=model or _env(ENV_MODEL) or DEFAULT_MODEL,
            api_key=api_key if api_key is not None else _env(ENV_API_KEY),
            timeout_s=timeout_s,
            max_retries=max_retries,
            cache_dir=cdir,
            backoff_s=backoff_s,
            schema_style=os.environ.get("FRAME_LLM_SCHEMA_STYLE", "").strip().lower() or "auto",
        )

    # ------------------------------------------------------------------------------------------------------------
    def _body(self, messages: list[dict[str, str]], max_tokens: int | None, temperature: float, json_mode: bool,
              schema: Mapping[str, Any] | None = None, schema_name: str = "answer",
              strict: bool = True) -> dict[str, Any]:
        if not messages or not all(isinstance(m, dict) and "role" in m and "content" in m for m in messages):
            raise ValueError("messages must be a non-empty list of {'role': ..., 'content': ...} dicts.")
        body: dict[str, Any] = {"model": self.model, "messages": messages, "temperature": temperature}
        if max_tokens is not None:
            body["max_tokens"] = int(max_tokens)
        if schema is not None and self.schema_style == "json_object":
            body["response_format"] = {"type": "json_object", "schema": dict(schema)}
        elif schema is not None:
            body["response_format"] = {"type": "json_schema",
                                       "json_schema": {"name": schema_name, "schema": dict(schema), "strict": strict}}
        elif json_mode:
            body["response_format"] = {"type": "json_object"}
        return body

    def _post(self, body: dict[str, Any]) -> tuple[dict[str, Any], int]:
        data = json.dumps(body).encode("utf-8")
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        attempt = 0
        while True:
            attempt += 1
            req = urllib.request.Request(self.url, data=data, headers=headers, method="POST")
            delay = self.backoff_s * (2 ** (attempt - 1))
            try:
                with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                    payload = resp.read()
                try:
                    return json.loads(payload.decode("utf-8")), attempt
                except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                    raise LLMResponseError(
                        f"{self.url} answered with a body that is not JSON ({exc}); is it an OpenAI-compatible "
                        f"chat-completions endpoint? First bytes: {payload[:200]!r}"
                    ) from exc
            except urllib.error.HTTPError as exc:
                detail = exc.read()[:500].decode("utf-8", "replace") if exc.fp is not None else ""
                if exc.code in _RETRY_STATUS and attempt <= self.max_retries:
                    ra = exc.headers.get("Retry-After") if exc.headers else None
                    if ra:
                        with contextlib.suppress(ValueError):
                            delay = min(30.0, max(delay, float(ra)))
                    logger.warning("LLM endpoint returned HTTP %s; retry %d/%d in %.2fs", exc.code, attempt, self.max_retries, delay)
                    self.stats.retries += 1
                    time.sleep(delay)
                    continue
                hint = {
                    401: " Check the API key (FRAME_LLM_API_KEY / OPENAI_API_KEY).",
                    403: " The key is not allowed to use this model or endpoint.",
                    404: f" Check the base URL ({self.base_url!r}) and the model name ({self.model!r}).",
                    400: " The server rejected the request (model name, response_format or max_tokens unsupported?).",
                }.get(exc.code, "")
                tries = f" after {attempt} attempt(s)" if attempt > 1 else ""
                raise LLMHTTPError(f"LLM endpoint {self.url} returned HTTP {exc.code}{tries}: {detail.strip()}{hint}", exc.code) from exc
            except (TimeoutError, urllib.error.URLError, ConnectionError) as exc:
                reason = exc.reason if isinstance(exc, urllib.error.URLError) else exc
                is_timeout = isinstance(reason, TimeoutError) or "timed out" in str(reason)
                if attempt <= self.max_retries:
                    logger.warning("LLM request failed (%s); retry %d/%d in %.2fs", reason, attempt, self.max_retries, delay)
                    self.stats.retries += 1
                    time.sleep(delay)
                    continue
                if is_timeout:
                    raise LLMTimeoutError(
                        f"LLM endpoint {self.url} did not answer within {self.timeout_s:g}s ({attempt} attempt(s)). "
                        "Raise the timeout (--llm-timeout) or check the server."
                    ) from exc
                raise LLMError(f"Cannot reach LLM endpoint {self.url} ({reason}) after {attempt} attempt(s). Is the server running?") from exc

    def chat(
        self,
        messages: list[dict[str, str]],
        max_tokens: int | None = 512,
        temperature: float = 0.0,
        json_mode: bool = False,
        use_cache: bool = True,
        schema: Mapping[str, Any] | None = None,
        schema_name: str = "answer",
        strict: bool = True,
    ) -> LLMResponse:
        """One chat completion (cached when the client has a cache and ``use_cache``); ``schema`` asks for
        structured output (``response_format`` ``json_schema``; ``strict`` as OpenAI defines it: every property
        required, no other keys; pass False for schemas with optional keys)."""
        body = self._body(messages, max_tokens, temperature, json_mode, schema, schema_name, strict)
        key = stable_hash({"url": self.url, **body}) if self.cache is not None and use_cache else None
        if key is not None and self.cache is not None:
            hit = self.cache.get(key)
            if isinstance(hit, dict) and isinstance(hit.get("text"), str):
                self.stats.cache_hits += 1
                self.last_response = LLMResponse(text=hit["text"], raw=hit.get("raw", {}), latency_s=0.0, cached=True, attempts=0)
                return self.last_response
        t0 = time.perf_counter()
        try:
            raw, attempts = self._post(body)
        except LLMHTTPError as exc:
            if schema is None or self.schema_style != "auto" or "json_schema" not in str(exc):
                raise
            logger.warning("%s rejects response_format json_schema; sending the schema as json_object + schema from "
                           "now on (FRAME_LLM_SCHEMA_STYLE=json_object skips this first try)", self.url)
            self.schema_style = "json_object"
            body = self._body(messages, max_tokens, temperature, json_mode, schema, schema_name, strict)
            t0 = time.perf_counter()
            raw, attempts = self._post(body)
        latency = time.perf_counter() - t0
        self.stats.calls += 1
        self.stats.latencies_s.append(latency)
        usage = raw.get("usage") if isinstance(raw, dict) else None
        if isinstance(usage, dict):
            self.stats.prompt_tokens += _count(usage.get("prompt_tokens"))
            self.stats.completion_tokens += _count(usage.get("completion_tokens"))
        text = _message_text(raw, self.url)
        self.last_response = LLMResponse(text=text, raw=raw, latency_s=latency, attempts=attempts)
        return self.last_response

    def store(self, messages: list[dict[str, str]], response: LLMResponse, max_tokens: int | None = 512,
              temperature: float = 0.0, json_mode: bool = False, schema: Mapping[str, Any] | None = None,
              schema_name: str = "answer", strict: bool = True) -> None:
        """Write ``response`` to the cache for this request (used after validating an answer)."""
        if self.cache is None or response.cached:
            return
        body = self._body(messages, max_tokens, temperature, json_mode, schema, schema_name, strict)
        self.cache.put(stable_hash({"url": self.url, **body}), {"text": response.text, "raw": response.raw, "model": self.model})

    def chat_text(self, messages: list[dict[str, str]], max_tokens: int | None = 512, temperature: float = 0.0) -> str:
        """The assistant message text of one completion (cached when enabled)."""
        resp = self.chat(messages, max_tokens=max_tokens, temperature=temperature)
        self.store(messages, resp, max_tokens, temperature)
        return resp.text

    def chat_json(
        self,
        messages: list[dict[str, str]],
        max_tokens: int | None = 512,
        temperature: float = 0.0,
        json_retries: int = 1,
        schema: Mapping[str, Any] | None = None,
        schema_name: str = "answer",
        strict: bool = True,
        check_schema: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """A JSON object answer (``response_format`` ``json_object``, or ``json_schema`` with ``schema``).

        With a ``schema`` the answer is also checked against it (:func:`schema_errors`, the subset of JSON Schema
        that structured output uses), or against ``check_schema`` when given (e.g. the schema without numeric bounds
        that the caller clips itself: llama.cpp's grammars enforce types and keys, not ``minimum``/``maximum``). Malformed JSON, a non-object or an answer outside the schema is asked for
        again ``json_retries`` times (bypassing the cache), then raises :class:`LLMResponseError`. Only a valid
        answer is cached.
        """
        last_err = ""
        for attempt in range(json_retries + 1):
            resp = self.chat(messages, max_tokens=max_tokens, temperature=temperature, json_mode=True,
                             use_cache=attempt == 0, schema=schema, schema_name=schema_name, strict=strict)
            obj = parse_json_object(resp.text)
            check = check_schema if check_schema is not None else schema
            problems = schema_errors(obj, check) if obj is not None and check is not None else []
            if obj is not None and not problems:
                self.store(messages, resp, max_tokens, temperature, json_mode=True, schema=schema,
                           schema_name=schema_name, strict=strict)
                return obj
            last_err = resp.text[:300] if obj is None else "; ".join(problems[:5])
            logger.warning("LLM answer is not a %s (attempt %d/%d): %r",
                           "JSON object" if obj is None else "valid answer for the schema", attempt + 1,
                           json_retries + 1, last_err)
        if schema is not None:
            raise LLMResponseError(
                f"The model {self.model!r} at {self.url} did not answer in the requested schema {schema_name!r} "
                f"{json_retries + 1} time(s); last problem: {last_err!r}. Use a server that supports response_format "
                "json_schema (OpenAI, llama.cpp's server), or a stronger model."
            )
        raise LLMResponseError(
            f"The model {self.model!r} at {self.url} returned malformed JSON {json_retries + 1} time(s); "
            f"last answer began: {last_err!r}. Use a model that supports response_format=json_object."
        )


_JSON_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,), "array": (list,), "string": (str,), "boolean": (bool,), "null": (type(None),),
    "integer": (int,), "number": (int, float),
}


def schema_errors(value: Any, schema: Mapping[str, Any] | None, path: str = "$", limit: int = 20) -> list[str]:
    """Where ``value`` breaks ``schema`` (empty when it fits), e.g. ``["$.weights[0].weight: expected number"]``.

    Covers the JSON Schema keywords structured output uses: ``type`` (one or a list), ``properties``,
    ``required``, ``additionalProperties`` (false or a schema), ``items``, ``enum``, ``const``, ``minimum`` /
    ``maximum``, ``minItems`` / ``maxItems``, ``anyOf``. Other keywords are ignored.
    """
    out: list[str] = []
    if not schema or len(out) >= limit:
        return out
    types = schema.get("type")
    if types is not None:
        names = [types] if isinstance(types, str) else list(types)
        ok = any(isinstance(value, _JSON_TYPES.get(t, ())) and not (t in ("integer", "number") and isinstance(value, bool))
                 for t in names)
        if not ok:
            return [f"{path}: expected {' or '.join(names)}, got {type(value).__name__}"]
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{path}: {value!r} is not one of the allowed values")
    if "const" in schema and value != schema["const"]:
        out.append(f"{path}: must be {schema['const']!r}")
    if isinstance(value, int | float) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            out.append(f"{path}: {value} is below the minimum {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            out.append(f"{path}: {value} is above the maximum {schema['maximum']}")
    if "anyOf" in schema and not any(not schema_errors(value, s, path) for s in schema["anyOf"]):
        out.append(f"{path}: matches none of the allowed forms")
    if isinstance(value, dict):
        props = schema.get("properties") or {}
        for key in schema.get("required") or []:
            if key not in value:
                out.append(f"{path}: missing required key {key!r}")
        extra = schema.get("additionalProperties", True)
        for key, v in value.items():
            if key in props:
                out += schema_errors(v, props[key], f"{path}.{key}", limit)
            elif extra is False:
                out.append(f"{path}: unexpected key {key!r}")
            elif isinstance(extra, Mapping):
                out += schema_errors(v, extra, f"{path}.{key}", limit)
    if isinstance(value, list):
        if "minItems" in schema and len(value) < schema["minItems"]:
            out.append(f"{path}: fewer than {schema['minItems']} items")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            out.append(f"{path}: more than {schema['maxItems']} items")
        if isinstance(schema.get("items"), Mapping):
            for i, v in enumerate(value):
                out += schema_errors(v, schema["items"], f"{path}[{i}]", limit)
    return out[:limit]


def _message_text(raw: dict[str, Any], url: str) -> str:
    try:
        content = raw["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError) as exc:
        err = raw.get("error") if isinstance(raw, dict) else None
        raise LLMResponseError(
            f"{url} answered without choices[0].message.content ({'error: ' + str(err) if err else 'keys: ' + str(list(raw)[:10]) if isinstance(raw, dict) else type(raw).__name__}); "
            "is it an OpenAI-compatible chat-completions endpoint?"
        ) from exc
    if not isinstance(content, str):
        raise LLMResponseError(f"{url} returned non-text message content ({type(content).__name__}).")
    return content


def parse_json_object(text: str) -> dict[str, Any] | None:
    """Parse a JSON object from a model answer, tolerating a ```json fence; None when it is not an object."""
    s = text.strip()
    if s.startswith("```"):
        s = s.strip("`")
        if s.lower().startswith("json"):
            s = s[4:]
        s = s.strip()
    try:
        obj = json.loads(s)
    except json.JSONDecodeError:
        start, end = s.find("{"), s.rfind("}")
        if start < 0 or end <= start:
            return None
        try:
            obj = json.loads(s[start : end + 1])
        except json.JSONDecodeError:
            return None
    return obj if isinstance(obj, dict) else None


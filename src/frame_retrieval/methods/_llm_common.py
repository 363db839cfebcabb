"""Helpers shared by the LLM-mediated baselines (CG-LLM, BBQ, EmbodiedRAG, HOV-SG; paper appendix B). numpy only.

* :func:`resolve_client`: the LLM client of a fit (``train.resources["llm"]``, else ``LLMClient.from_config()``);
* :func:`short_text`, :func:`full_text`, :class:`Adjacency`: the object text the prompts show (short caption = the
  caption's ``Type:`` field, full caption on one line, up to k scene-graph neighbours);
* :func:`parse_indices`: a robust parser of "comma-separated 1-based indices" answers;
* :func:`ask`: one timed LLM call that turns a bad answer into ``None`` (logged) instead of an exception;
* :func:`full_ranking`, :func:`rank_result`: the full ranking every method returns;
* :class:`LLMMethod`: the common ``fit`` (client, query-caption fallback order, counters).

Ranking rule (all four methods): the LLM-ranked objects first, in the LLM's order; then the rest of the retrieval
stage's candidates in that stage's order; then every other object in a deterministic fallback order (descending
cosine similarity, ties in scene order). Scores are ``n, n-1, ..., 1`` (finite, strictly decreasing).

Errors: a configuration problem (no endpoint, HTTP 401/403/404, an unreachable server) raises; a bad answer (no
parseable index, malformed JSON, a timeout, another HTTP error after the client's retries) is logged, counted in
``n_fallbacks_`` and replaced by the retrieval stage's order, so one bad answer never stops a benchmark run.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from frame_retrieval.llm.client import LLMHTTPError, LLMResponseError, LLMTimeoutError
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.methods._baselines import (
    QueryEmbeddings,
    SceneCache,
    check_text_space,
    l2_rows,
    object_array,
    protocol_query_texts,
    resource,
)
from frame_retrieval.methods.base import RankResult, TrainingData, check_is_fitted

logger = logging.getLogger(__name__)

#: HTTP statuses that mean the configuration is wrong (key, permissions, URL/model): raised, never fallen back on.
CONFIG_HTTP_STATUS = frozenset({401, 403, 404})
#: The paper runs every LLM step at temperature 0 (appendix B).
TEMPERATURE = 0.0

_INT_RE = re.compile(r"-?\d+(?:\.\d+)?")
_TYPE_RE = re.compile(r"^\s*type\s*:\s*(.+?)\s*$", re.IGNORECASE | re.MULTILINE)
_WS_RE = re.compile(r"\s+")


@runtime_checkable
class ChatClient(Protocol):
    """What the methods need of an LLM client (:class:`frame_retrieval.llm.LLMClient` has it)."""

    def chat_text(self, messages: list[dict[str, str]], max_tokens: int | None = ..., temperature: float = ...) -> str:
        """The assistant's answer text to ``messages``."""
        ...


def resolve_client(train: TrainingData, method: str) -> ChatClient:
    """The LLM client: ``train.resources["llm"]`` when present, else :meth:`LLMClient.from_config` (environment).

    Raises:
        LLMConfigError: no resource and no endpoint configured (``FRAME_LLM_BASE_URL``); the message names the method.
        TypeError: the resource has no ``chat_text`` method.
    """
    client = train.resources.get("llm") if train.resources else None
    if client is None:
        from frame_retrieval.llm.client import LLMClient, LLMConfigError

        try:
            client = LLMClient.from_config()
        except LLMConfigError as exc:
            raise LLMConfigError(
                f"Method {method!r} ranks with an LLM and needs an endpoint: pass resources={{'llm': LLMClient(...)}} "
                f"to fit, or configure one in the environment. {exc}"
            ) from exc
    if not callable(getattr(client, "chat_text", None)):
        raise TypeError(
            f"Method {method!r}: resources['llm'] must be an LLM client with chat_text(messages, max_tokens=..., "
            f"temperature=...) (frame_retrieval.llm.LLMClient); got {type(client).__name__}."
        )
    return client


# ---- object text ------------------------------------------------------------------------------------------------


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines between caption fields included) collapsed to one space."""
    return _WS_RE.sub(" ", text).strip()


def short_text(obj: ObjectNode) -> str:
    """The short caption (the caption's ``Type:`` field, paper appendix "Per-object caption").

    ``obj.short_caption`` when set; else the ``Type:`` line of ``obj.caption``; else the raw category (``_`` as space).
    """
    if obj.short_caption.strip():
        return one_line(obj.short_caption)
    m = _TYPE_RE.search(obj.caption)
    if m:
        return one_line(m.group(1))
    return obj.category.replace("_", " ").strip() or "object"


def full_text(obj: ObjectNode) -> str:
    """The full (six-field) caption on one line, its lines (fields) joined by `` | ``; the short caption when the
    object has no caption."""
    lines = [one_line(ln) for ln in obj.caption.splitlines() if ln.strip()]
    return " | ".join(lines) if lines else short_text(obj)


def format_xyz(v: Sequence[float]) -> str:
    """``(x, y, z)`` with two decimals (metres)."""
    return "(" + ", ".join(f"{float(c):.2f}" for c in v) + ")"


class Adjacency:
    """The scene graph of one scene for prompts: per object, its outgoing edges in stored order.

    ``neighbours(i, k)`` gives up to ``k`` ``(relation, neighbour row)`` pairs of object row ``i`` (the same edges as
    :meth:`Scene.neighbours`, edges to unknown ids skipped); built in O(n_edges).
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.index = {oid: i for i, oid in enumerate(scene.object_ids)}
        self._out: dict[int, list[tuple[str, int]]] = {}
        for e in scene.edges:
            s, o = self.index.get(e.subject), self.index.get(e.object)
            if s is None or o is None:
                continue
            self._out.setdefault(s, []).append((e.relation.replace("_", " ").strip(), o))

    def neighbours(self, i: int, limit: int) -> list[tuple[str, int]]:
        return self._out.get(i, [])[: max(0, limit)]

    def phrases(self, i: int, limit: int, article: bool = True) -> list[str]:
        """``"on a table"`` (``article``) or ``"on table"`` per neighbour, the neighbour named by its short caption."""
        sep = " a " if article else " "
        return [f"{rel}{sep}{short_text(self.scene.objects[j])}" for rel, j in self.neighbours(i, limit)]


# ---- answers ----------------------------------------------------------------------------------------------------


def parse_indices(text: str, n: int, limit: int | None = None) -> list[int]:
    """0-based rows from an answer of 1-based indices, in the answer's order.

    Integers outside ``1..n``, repeats, decimals (``0.9``), negative numbers and every non-number are ignored; at
    most ``limit`` rows are kept. ``"3, 1, 3, 99, chair, 2"`` with ``n=5`` gives ``[2, 0, 1]``.
    """
    out: list[int] = []
    seen: set[int] = set()
    for tok in _INT_RE.findall(text or ""):
        if "." in tok or tok.startswith("-"):
            continue
        k = int(tok)
        if 1 <= k <= n and k not in seen:
            seen.add(k)
            out.append(k - 1)
            if limit is not None and len(out) >= limit:
                break
    return out


def user(prompt: str) -> list[dict[str, str]]:
    """The chat messages of a one-prompt call."""
    return [{"role": "user", "content": prompt}]


def _recoverable(exc: Exception) -> bool:
    if isinstance(exc, LLMHTTPError):
        return exc.status not in CONFIG_HTTP_STATUS
    return isinstance(exc, LLMResponseError | LLMTimeoutError)


def ask(client: ChatClient, prompt: str, max_tokens: int, method: str) -> tuple[str | None, float]:
    """One LLM call at temperature 0: ``(answer text or None when the call failed recoverably, elapsed ms)``."""
    t0 = time.perf_counter()
    try:
        text = client.chat_text(user(prompt), max_tokens=max_tokens, temperature=TEMPERATURE)
    except Exception as exc:
        if not _recoverable(exc):
            raise
        logger.warning("%s: LLM call failed (%s); falling back to the retrieval order", method, exc)
        return None, (time.perf_counter() - t0) * 1000.0
    return text, (time.perf_counter() - t0) * 1000.0


# ---- rankings ---------------------------------------------------------------------------------------------------


def order_by(scores: np.ndarray) -> list[int]:
    """Rows by descending ``scores`` ``[n]``, ties in scene order."""
    return [int(i) for i in np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")]


def full_ranking(n: int, *orders: Sequence[int]) -> list[int]:
    """Every row ``0..n-1`` once: the rows of ``orders`` in turn (first occurrence wins), then any left in scene order."""
    seen: set[int] = set()
    out: list[int] = []
    for order in (*orders, range(n)):
        for i in order:
            i = int(i)
            if 0 <= i < n and i not in seen:
                seen.add(i)
                out.append(i)
    return out


def rank_result(scene: Scene, order: Sequence[int], llm_ms: float, t_start: float) -> RankResult:
    """A :class:`RankResult` for the full ``order`` ``[n]`` (rows): scores ``n .. 1``; decompose_ms = the LLM calls,
    score_ms = the rest of the wall time since ``t_start`` (``time.perf_counter``)."""
    n = scene.n_objects
    if sorted(order) != list(range(n)):
        raise ValueError(f"internal error: ranking of scene {scene.scene_id!r} is not a permutation of its {n} rows")
    ids = scene.object_ids
    scores = np.arange(n, 0, -1, dtype=np.float64)
    total = (time.perf_counter() - t_start) * 1000.0
    return RankResult([ids[i] for i in order], scores, decompose_ms=llm_ms, score_ms=max(0.0, total - llm_ms))


class LLMMethod:
    """Base of the LLM baselines: ``fit`` resolves the client and the caption-cosine fallback order.

    Subclasses set ``name`` and ``needs`` and implement ``rank``. ``n_calls_`` counts LLM calls and ``n_fallbacks_``
    the answers that could not be used (failed call or nothing parseable).
    """

    name = "llm-method"
    needs: frozenset[str] = frozenset({"llm", "text", "text_encoder"})
    #: the resource of the fallback encoder and the scene array it matches.
    fallback_encoder = "text_encoder"
    fallback_array = "text"

    def fit(self, train: TrainingData) -> Any:
        """Resolve the LLM client and the fallback encoder; encode the protocol's query forms once (no training)."""
        self.client_ = resolve_client(train, self.name)
        enc = resource(train, self.fallback_encoder, self.name)
        self.queries_ = QueryEmbeddings(enc)
        self.queries_.warm(protocol_query_texts(train))
        self._rows = SceneCache(l2_rows)
        self.n_calls_ = 0
        self.n_fallbacks_ = 0
        return self

    def _check(self) -> None:
        check_is_fitted(self, ["client_", "queries_"])

    def begin(self, scene: Scene, query: str) -> tuple[float, list[int]]:
        """Start one ranking (after checking the fit): (the clock's start, the fallback order of the scene's
        objects by :meth:`similarity`, best first)."""
        self._check()
        t0 = time.perf_counter()
        return t0, order_by(self.similarity(scene, query))

    def similarity(self, scene: Scene, query: str) -> np.ndarray:
        """``[n_objects]`` cosine between the query (fallback encoder) and the scene's normalised fallback array."""
        if self.fallback_array == "text":
            check_text_space(scene, self.queries_.encoder, self.name)
        arr = object_array(scene, self.fallback_array, self.name, self.queries_.dim)
        q, _ = self.queries_.get(query)
        out: np.ndarray = self._rows.get(scene.scene_id, arr) @ q
        return out

    def call(self, prompt: str, max_tokens: int) -> tuple[str | None, float]:
        """One counted LLM call (see :func:`ask`)."""
        self.n_calls_ += 1
        return ask(self.client_, prompt, max_tokens, self.name)

    def call_indices(
        self, prompt: str, max_tokens: int, n: int, limit: int | None = None
    ) -> tuple[list[int] | None, float]:
        """One counted call whose answer is parsed with :func:`parse_indices`; None (logged) when nothing parses."""
        text, ms = self.call(prompt, max_tokens)
        rows = parse_indices(text, n, limit) if text is not None else []
        if not rows:
            self.n_fallbacks_ += 1
            if text is not None:
                logger.warning("%s: no valid index in the LLM answer %r; falling back", self.name, text[:200])
            return None, ms
        return rows, ms


__all__ = [
    "CONFIG_HTTP_STATUS",
    "TEMPERATURE",
    "Adjacency",
    "ChatClient",
    "LLMMethod",
    "ask",
    "format_xyz",
    "full_ranking",
    "full_text",
    "one_line",
    "order_by",
    "parse_indices",
    "rank_result",
    "resolve_client",
    "short_text",
    "user",
]

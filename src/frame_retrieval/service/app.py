"""The FastAPI application: thin endpoints over :class:`frame_retrieval.service.core.FrameService`.

Importing this module needs fastapi and pydantic (``pip install 'frame-retrieval[service]'``); use
:func:`frame_retrieval.service.create_app`, which fails with that hint when they are missing.

Endpoints (JSON in, JSON out; interactive docs at ``/docs``):

- ``GET /health``: status and what is loaded.
- ``GET /scenes``: scene ids and object counts.
- ``GET /scenes/{scene_id}/objects``: object ids, rows, categories, short captions, rooms.
- ``GET /vocabulary``: the 47 attributes by family, and which have a probe.
- ``POST /decompose`` ``{"query", "backend"?}``: the decomposition (weights, exclusions, unknown, note, backend).
- ``POST /query`` ``{"scene_id", "query", "top_k"?=5, "backend"?}``: the ranked answer with per-attribute evidence.

Errors: 404 ``{"detail": msg, "scene_id", "close"}`` for an unknown scene; 422 ``{"detail": [{"loc", "msg",
"type"}, ...]}`` naming the bad field (FastAPI's validation shape, also used for values the engine refuses);
503/502 ``{"detail": msg}`` when the llm backend is not configured / did not answer.

Malformed bodies never reach the endpoints (:class:`BodyGuard`, an ASGI middleware): a body over
``max_body_bytes`` is 413, one that is not UTF-8, not JSON or nested deeper than ``max_json_depth`` is 400, and a
string holding a lone UTF-16 surrogate (``"\\ud800"``, which JSON allows but UTF-8 cannot carry) is 422 naming the
field; each answers ``{"detail": msg}`` (422: the validation shape) saying what to fix. Limits:
:class:`frame_retrieval.limits.InputLimits` (``FRAME_MAX_BODY_BYTES``, ``FRAME_MAX_JSON_DEPTH``).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Awaitable, Callable, Mapping, MutableMapping
from typing import Any, Literal

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from frame_retrieval.limits import InputLimits, describe_unicode_error, first_lone_surrogate, json_depth
from frame_retrieval.service.core import FrameService, RequestFieldError, ServiceError, UnknownSceneError

logger = logging.getLogger(__name__)

Backend = Literal["lexicon", "target", "llm", "oracle"]


# ---------------------------------------------------------------------------------------------------- requests
class QueryRequest(BaseModel):
    """Body of ``POST /query``."""

    model_config = ConfigDict(extra="forbid")

    scene_id: str = Field(..., min_length=1, description="A scene id from GET /scenes.", examples=["house_000"])
    query: str = Field(
        ...,
        min_length=1,
        max_length=2000,
        description="The query text (with backend 'oracle': a composition name).",
        examples=["a wooden table, preferably not metal"],
    )
    top_k: int | None = Field(
        5, ge=1, le=1_000_000, strict=True,
        description="How many objects to return, best first (at most 1000000); null for all of them."
    )
    backend: Backend | None = Field(None, description="Decomposer; default: the one the service was started with.")


class DecomposeRequest(BaseModel):
    """Body of ``POST /decompose``."""

    model_config = ConfigDict(extra="forbid")

    query: str = Field(..., min_length=1, max_length=2000, examples=["a large metal cabinet"])
    backend: Backend | None = Field(None, description="Decomposer; default: the one the service was started with.")


# --------------------------------------------------------------------------------------------------- responses
class DecompositionOut(BaseModel):
    """Attribute weights of a query (``frame_retrieval.queries.Decomposition.to_json``)."""

    weights: dict[str, float]
    exclusions: dict[str, float]
    unknown: list[str]
    note: str
    backend: str


class RankedObjectOut(BaseModel):
    """One ranked object with its score and the per-attribute evidence ``{attribute: s_a(o)}``."""

    object_id: str
    row: int
    score: float
    evidence: dict[str, float]


class AnswerOut(BaseModel):
    """``frame_retrieval.retrieval.Answer.to_json`` plus the query, ``top_k`` and the decomposition."""

    scene_id: str | None
    weights: dict[str, float]
    exclusions: dict[str, float]
    dropped: list[str]
    note: str
    ranked: list[RankedObjectOut]
    query: str
    top_k: int | None
    decomposition: DecompositionOut


class SceneOut(BaseModel):
    scene_id: str
    n_objects: int
    n_rooms: int


class ScenesOut(BaseModel):
    scenes: list[SceneOut]


class ObjectOut(BaseModel):
    object_id: str
    row: int
    category: str
    short_caption: str
    room: str | None


class ObjectsOut(BaseModel):
    scene_id: str
    n_objects: int
    objects: list[ObjectOut]


class VocabularyOut(BaseModel):
    n_attributes: int
    families: dict[str, list[str]]
    probed: list[str]
    unprobed: dict[str, str]


# --------------------------------------------------------------------------------------------------- the app
def _error_response(exc: ServiceError) -> JSONResponse:
    if isinstance(exc, UnknownSceneError):
        body: dict[str, Any] = {"detail": exc.message, "scene_id": exc.scene_id, "close": exc.close}
    elif isinstance(exc, RequestFieldError):
        body = {"detail": [{"loc": ["body", exc.field], "msg": exc.message, "type": "value_error"}]}
    else:
        body = {"detail": exc.message}
    return JSONResponse(status_code=exc.status, content=body)


Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]


class BodyGuard:
    """ASGI middleware: reads a request body within ``max_body_bytes`` and refuses malformed JSON before FastAPI.

    The limits are read from ``app.state.input_limits`` at each request (``frame serve --max-body-bytes`` sets
    them); the body, once accepted, is replayed to the app unchanged.
    """

    def __init__(self, app: Any, limits: Callable[[], InputLimits]) -> None:
        self.app = app
        self.limits = limits

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        limits = self.limits()
        cap = limits.max_body_bytes
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        declared = headers.get("content-length", "")
        if declared.strip().isdigit() and int(declared) > cap:
            await self._refuse(send, 413, self._too_large(int(declared), cap))
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > cap:
                await self._refuse(send, 413, self._too_large(size, cap, exact=False))
                return
            chunks.append(chunk)
            more = bool(message.get("more_body", False))
        body = b"".join(chunks)
        problem = self._problem(body, limits)
        if problem is not None:
            await self._refuse(send, *problem)
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    @staticmethod
    def _too_large(size: int, cap: int, exact: bool = True) -> str:
        got = f"{size:,} bytes" if exact else f"more than {cap:,} bytes"
        return (
            f"The request body is {got}; the limit is {cap:,} bytes (FRAME_MAX_BODY_BYTES, or frame serve "
            "--max-body-bytes). Send a smaller body: a query is at most 2000 characters."
        )

    @staticmethod
    def _problem(body: bytes, limits: InputLimits) -> tuple[int, Any] | None:
        """(status, detail) for a body that is not UTF-8 JSON within the depth limit, else None."""
        if not body.strip():
            return None  # FastAPI answers 422 "Field required" for a missing body
        try:
            text = body.decode("utf-8")
        except UnicodeDecodeError as exc:
            return 400, (
                f"The request body is not UTF-8: {describe_unicode_error(exc)}. Send JSON encoded as UTF-8 "
                "(Content-Type: application/json)."
            )
        depth = json_depth(text)
        if depth > limits.max_json_depth:
            return 400, (
                f"The request body is JSON nested {depth:,} levels deep; the limit is {limits.max_json_depth} "
                "(FRAME_MAX_JSON_DEPTH). Send a flat JSON object such as {\"scene_id\": ..., \"query\": ...}."
            )
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            return 400, (
                f"The request body is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}. Send a "
                "JSON object such as {\"scene_id\": \"house_000\", \"query\": \"a wooden table\"}."
            )
        except (ValueError, RecursionError) as exc:  # pragma: no cover - the checks above come first
            return 400, f"The request body cannot be read as JSON ({exc}). Send a flat JSON object."
        found = first_lone_surrogate(value)
        if found is not None:
            path, _ = found
            return 422, [{
                "loc": ["body", *path],
                "msg": "contains a lone UTF-16 surrogate escape (such as \\ud800 without its pair), which is not "
                       "text; send valid Unicode (a surrogate pair, or the character itself in UTF-8)",
                "type": "value_error",
            }]
        return None

    @staticmethod
    async def _refuse(send: Send, status: int, detail: Any) -> None:
        body = json.dumps({"detail": detail}, ensure_ascii=True).encode("ascii")
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


def build_app(service: FrameService, limits: InputLimits | None = None) -> FastAPI:
    """The FastAPI app serving ``service`` (kept in ``app.state.service``).

    Args:
        service: the engine.
        limits: request body limits (default :meth:`InputLimits.from_env`); kept in ``app.state.input_limits``.
    """
    from frame_retrieval import __version__

    app = FastAPI(
        title="FRAME retrieval service",
        version=__version__,
        description=(
            "Rank the objects of a scene memory for a natural-language query with FRAME "
            "(factored retrieval via attribute readouts): score(o, q) = Σ_a w_a s_a(o) / Σ_a w_a."
        ),
    )
    app.state.service = service
    app.state.input_limits = limits or InputLimits.from_env()
    app.add_middleware(BodyGuard, limits=lambda: app.state.input_limits)

    @app.exception_handler(ServiceError)
    async def _service_error(request: Request, exc: ServiceError) -> JSONResponse:
        if exc.status >= 500:
            logger.warning("%s %s: %s", request.method, request.url.path, exc.message)
        return _error_response(exc)

    @app.get("/", include_in_schema=False)
    def root() -> dict[str, Any]:
        return {
            "service": "frame-retrieval",
            "docs": "/docs",
            "endpoints": ["GET /health", "GET /scenes", "GET /scenes/{scene_id}/objects", "GET /vocabulary",
                          "POST /decompose", "POST /query"],
        }

    @app.get("/health", summary="Status and what is loaded")
    def health() -> dict[str, Any]:
        return service.health()

    @app.get("/scenes", response_model=ScenesOut, summary="Scene ids and object counts")
    def scenes() -> dict[str, Any]:
        return service.list_scenes()

    @app.get("/scenes/{scene_id}/objects", response_model=ObjectsOut, summary="The objects of one scene")
    def objects(scene_id: str) -> dict[str, Any]:
        return service.objects(scene_id)

    @app.get("/vocabulary", response_model=VocabularyOut, summary="Attributes by family, and which have a probe")
    def vocabulary() -> dict[str, Any]:
        return service.vocabulary()

    @app.post("/decompose", response_model=DecompositionOut, summary="Query text -> attribute weights")
    def decompose(body: DecomposeRequest) -> dict[str, Any]:
        return service.decompose(body.query, body.backend).to_json()

    @app.post("/query", response_model=AnswerOut, summary="Rank a scene's objects for a query")
    def query(body: QueryRequest) -> dict[str, Any]:
        return service.query(body.scene_id, body.query, top_k=body.top_k, backend=body.backend)

    return app


def create_app(
    memory_dir: str | os.PathLike[str],
    probes_dir: str | os.PathLike[str],
    decomposer: str = "lexicon",
    *,
    llm_config: Mapping[str, Any] | None = None,
    write_caches: bool = False,
    limits: InputLimits | None = None,
) -> FastAPI:
    """Load the memory and probes once (score caches ensured in RAM) and return the FastAPI app.

    See :class:`frame_retrieval.service.core.FrameService` for the arguments and errors; ``limits`` bound request
    bodies (default :meth:`InputLimits.from_env`).
    """
    service = FrameService(memory_dir, probes_dir, decomposer, llm_config=llm_config, write_caches=write_caches)
    return build_app(service, limits)

"""The FastAPI application: thin endpoints over :class:`frame_retrieval.service.core.FrameService`.

Importing this module needs fastapi and pydantic (``pip install 'frame-retrieval[service]'``); use
:func:`frame_retrieval.service.create_app`, which fails with that hint when they are missing.

The API is versioned under ``/v1`` (the endpoints, bodies and errors: docs/service.md; interactive docs at ``/docs``,
served from the package so they work offline; the web page at ``/ui``). The unversioned paths of the first release
(``/health``, ``/scenes``, ``/query``, ...) stay as aliases, hidden from the schema.

Three ASGI layers run before FastAPI, outermost first:

- :class:`TokenGuard`: with a token set, every ``/v1`` request (and every alias) needs ``Authorization: Bearer
  <token>``; else 401 saying how to send it. The page shell, the docs shell and the schema are public (they hold
  no memory data; the page asks for the token).
- :class:`FastQuery`: ``POST /v1/query`` with a well-formed body is answered here (orjson in and out, no
  pydantic, no threadpool); any body it does not accept as is goes on to FastAPI, so every error keeps FastAPI's
  shape.
- :class:`BodyGuard`: a body over the limit is 413 (writes and batches have their own, larger limits), a body that
  is not UTF-8, not JSON or nested too deeply is 400, a lone UTF-16 surrogate is 422; each ``{"detail": msg}``.
"""

from __future__ import annotations

import hmac
import json
import logging
import os
from collections.abc import Awaitable, Callable, Mapping, MutableMapping
from pathlib import Path
from typing import Any, Literal

from fastapi import APIRouter, FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from frame_retrieval.limits import InputLimits, describe_unicode_error, first_lone_surrogate, json_depth
from frame_retrieval.service.core import FrameService, ServiceError, ServiceLimits

try:  # orjson is part of the service extra; the standard library is the fallback
    import orjson

    def _dumps(value: Any) -> bytes:
        return orjson.dumps(value)

    def _loads(data: bytes) -> Any:
        return orjson.loads(data)

except ImportError:  # pragma: no cover - orjson is installed with the service extra

    def _dumps(value: Any) -> bytes:
        return json.dumps(value, ensure_ascii=False, separators=(",", ":")).encode()

    def _loads(data: bytes) -> Any:
        return json.loads(data)


logger = logging.getLogger(__name__)

Backend = Literal["lexicon", "target", "llm", "oracle"]
STATIC = Path(__file__).parent / "static"
API = "/v1"


# ---------------------------------------------------------------------------------------------------- requests
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class QueryRequest(_Strict):
    """Body of ``POST /v1/query``."""

    scene_id: str = Field(
        ..., min_length=1, max_length=512, description="A scene id from GET /v1/scenes.", examples=["house_000"]
    )
    query: str = Field(
        ...,
        min_length=1,
        max_length=2000,
        description="The query text (with backend 'oracle': a composition name).",
        examples=["a wooden table, preferably not metal"],
    )
    top_k: int | None = Field(
        5,
        ge=1,
        le=1_000_000,
        strict=True,
        description="How many objects to return, best first (at most 1000000); null for all of them.",
    )
    backend: Backend | None = Field(None, description="Decomposer; default: the one the service was started with.")


class BatchRequest(_Strict):
    """Body of ``POST /v1/query/batch``: several queries (each on its own scene), answered in order."""

    queries: list[QueryRequest] = Field(
        ...,
        min_length=1,
        max_length=1000,
        description="The queries (at most the service's batch limit, 64 by default).",
    )


class SearchRequest(_Strict):
    """Body of ``POST /v1/search``: one query ranked over the objects of every scene (or of ``scene_ids``)."""

    query: str = Field(..., min_length=1, max_length=2000, examples=["a wooden table"])
    top_k: int | None = Field(5, ge=1, le=1_000_000, strict=True, description="Hits over all scenes; null for all.")
    scene_ids: list[str] | None = Field(None, max_length=100_000, description="Only these scenes (default: all).")
    backend: Backend | None = Field(None, description="Decomposer; default: the one the service was started with.")


class DecomposeRequest(_Strict):
    """Body of ``POST /v1/decompose``."""

    query: str = Field(..., min_length=1, max_length=2000, examples=["a large metal cabinet"])
    backend: Backend | None = Field(None, description="Decomposer; default: the one the service was started with.")


Vec3 = tuple[float, float, float]


class ObjectFields(_Strict):
    """An object's fields (all but its id). ``embeddings``: name -> vector, e.g. ``{"visual": [...]}``; the names
    and dimensions of the scene's other objects (for a scene without objects: those the probes read)."""

    category: str = Field("", max_length=512, examples=["Table"])
    asset_id: str = Field("", max_length=512)
    labels: dict[str, bool] = Field(default_factory=dict, description="Attribute -> true/false (absent: unknown).")
    center: Vec3 = Field((0.0, 0.0, 0.0), description="Box centre (x, y, z) in metres, z up.")
    size: Vec3 = Field((0.0, 0.0, 0.0), description="Box extent (x, y, z) in metres.")
    room: str | None = Field(None, max_length=512, description="The id of the object's room.")
    caption: str = Field("", max_length=20_000)
    short_caption: str = Field("", max_length=2000)
    extra: dict[str, Any] = Field(default_factory=dict, description="Free JSON metadata.")
    embeddings: dict[str, list[float]] = Field(default_factory=dict, description="Name -> vector (finite numbers).")


class ObjectIn(ObjectFields):
    """One object to store."""

    object_id: str = Field(..., min_length=1, max_length=512, examples=["o042"])


class RoomIn(_Strict):
    room_id: str = Field(..., min_length=1, max_length=512)
    room_type: str = Field(..., max_length=512)


class SceneBody(_Strict):
    """A whole scene (``PUT /v1/scenes/{scene_id}``)."""

    rooms: list[RoomIn] = Field(default_factory=list)
    objects: list[ObjectIn] = Field(default_factory=list)
    edges: list[tuple[str, str, str]] = Field(default_factory=list, description="[subject, relation, object] ids.")
    meta: dict[str, Any] = Field(default_factory=dict)


class SceneIn(SceneBody):
    """A new scene (``POST /v1/scenes``)."""

    scene_id: str = Field(..., min_length=1, max_length=512, pattern=r"^[^\x00-\x1f/\\]+$", examples=["kitchen_1"])


class ObjectsIn(_Strict):
    """Objects to append to a scene."""

    objects: list[ObjectIn] = Field(..., min_length=1)


class RemoveObjectsIn(_Strict):
    object_ids: list[str] = Field(..., min_length=1)


# --------------------------------------------------------------------------------------------------- responses
class DecompositionOut(BaseModel):
    """Attribute weights of a query (``frame_retrieval.queries.Decomposition.to_json``)."""

    weights: dict[str, float]
    exclusions: dict[str, float]
    unknown: list[str] = []
    note: str = ""
    backend: str = ""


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


class BatchItemOut(BaseModel):
    status: int
    answer: AnswerOut | None = None
    error: dict[str, Any] | None = None


class BatchOut(BaseModel):
    results: list[BatchItemOut]


class HitOut(BaseModel):
    scene_id: str
    object_id: str
    row: int
    score: float
    evidence: dict[str, float]


class SearchOut(BaseModel):
    weights: dict[str, float]
    exclusions: dict[str, float]
    dropped: list[str]
    note: str
    n_scenes: int
    n_objects: int
    computed: list[str]
    hits: list[HitOut]
    query: str
    top_k: int | None
    decomposition: DecompositionOut


class SceneSummaryOut(BaseModel):
    scene_id: str
    n_objects: int
    n_rooms: int


class ScenesOut(BaseModel):
    scenes: list[SceneSummaryOut]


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


class PlanObjectOut(BaseModel):
    object_id: str
    row: int
    category: str
    room: str | None
    center: list[float]
    size: list[float]
    short_caption: str
    caption: str


class RoomOut(BaseModel):
    room_id: str
    room_type: str


class SceneOut(BaseModel):
    scene_id: str
    version: int
    n_objects: int
    rooms: list[RoomOut]
    edges: list[list[str]]
    arrays: dict[str, int]
    objects: list[PlanObjectOut]


class WrittenOut(BaseModel):
    scene_id: str
    n_objects: int
    version: int
    created: bool | None = None


class DeletedOut(BaseModel):
    scene_id: str
    deleted: bool


class VocabularyOut(BaseModel):
    n_attributes: int
    families: dict[str, list[str]]
    probed: list[str]
    unprobed: dict[str, str]


class HealthOut(BaseModel):
    status: str
    version: str
    api: str
    n_scenes: int
    n_objects: int
    probes: dict[str, Any]
    caches: dict[str, int]
    store: dict[str, Any]
    default_backend: str
    backends: list[str]


class ErrorOut(BaseModel):
    """An error: ``detail`` says what is wrong and how to fix it (422: a list naming each bad field)."""

    detail: Any


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    what = {
        400: "Malformed body",
        401: "Missing or wrong token",
        404: "Unknown scene or object",
        409: "Conflict (exists, read-only memory, busy)",
        413: "Body too large",
        422: "Invalid field",
        429: "LLM rate limit",
        502: "LLM failed",
        503: "LLM not configured",
    }
    return {c: {"model": ErrorOut, "description": what[c]} for c in codes}


READ_ERRORS = _errors(401)
SCENE_ERRORS = _errors(401, 404)
BODY_ERRORS = (400, 401, 413, 422)
QUERY_ERRORS = _errors(*BODY_ERRORS, 404, 429, 502, 503)
WRITE_ERRORS = _errors(*BODY_ERRORS, 404, 409)


# --------------------------------------------------------------------------------------------------- ASGI layers
Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]


async def _send_json(send: Send, status: int, body: bytes, headers: list[tuple[bytes, bytes]] | None = None) -> None:
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *(headers or []),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


def _header(scope: Scope, name: bytes) -> str:
    for k, v in scope.get("headers", []):
        if k.lower() == name:
            return str(v.decode("latin-1"))
    return ""


#: Paths any client may GET without the token: the page and docs shells, their assets, the schema (no memory data).
PUBLIC_PREFIXES = ("/ui", "/static/", "/docs", "/openapi.json")


class TokenGuard:
    """ASGI middleware: with ``token()`` set, every request but the public shells needs ``Authorization: Bearer``."""

    def __init__(self, app: Any, token: Callable[[], str | None]) -> None:
        self.app = app
        self.token = token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        token = self.token()
        if scope["type"] != "http" or not token:
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        if scope.get("method") in ("GET", "HEAD") and (path == "/" or path.startswith(PUBLIC_PREFIXES)):
            await self.app(scope, receive, send)
            return
        got = _header(scope, b"authorization")
        scheme, _, value = got.partition(" ")
        if scheme.lower() == "bearer" and hmac.compare_digest(value.strip().encode(), token.encode()):
            await self.app(scope, receive, send)
            return
        if not got:
            msg = (
                "This service needs a token: send the header 'Authorization: Bearer <token>' with the token the "
                "service was started with (frame serve --token, or FRAME_SERVICE_TOKEN)."
            )
        elif scheme.lower() != "bearer":
            msg = f"The Authorization header must be 'Bearer <token>'; got the scheme {scheme!r}."
        else:
            msg = "The token is wrong. Send the token the service was started with (frame serve --token)."
        await _send_json(send, 401, _dumps({"detail": msg}), [(b"www-authenticate", b'Bearer realm="frame"')])


class BodyGuard:
    """ASGI middleware: reads a request body within its limit and refuses malformed JSON before FastAPI.

    The limits are read at each request (``limits()``: the query limit :class:`InputLimits`, and for writes and
    batches ``write_cap()`` bytes); the body, once accepted, is replayed to the app unchanged.
    """

    def __init__(self, app: Any, limits: Callable[[], InputLimits], write_cap: Callable[[str], int | None]) -> None:
        self.app = app
        self.limits = limits
        self.write_cap = write_cap

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT", "PATCH", "DELETE"):
            await self.app(scope, receive, send)
            return
        limits = self.limits()
        special = self.write_cap(scope.get("path", ""))
        cap = special if special is not None else limits.max_body_bytes
        declared = _header(scope, b"content-length")
        if declared.strip().isdigit() and int(declared) > cap:
            await self._refuse(send, 413, self._too_large(int(declared), cap, special is not None))
            return
        read = await _read_body(receive, cap)
        if read is None:  # the client went away
            return
        body, complete = read
        if not complete:
            await self._refuse(send, 413, self._too_large(len(body), cap, special is not None, exact=False))
            return
        problem = self._problem(body, limits)
        if problem is not None:
            await self._refuse(send, *problem)
            return
        await self.app(scope, _replay(body, receive), send)

    @staticmethod
    def _too_large(size: int, cap: int, write: bool, exact: bool = True) -> str:
        got = f"{size:,} bytes" if exact else f"more than {cap:,} bytes"
        if write:
            return (
                f"The request body is {got}; the limit for writes and batches is {cap:,} bytes (frame serve "
                "--max-write-body-bytes). Send fewer objects or queries per request."
            )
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
                '(FRAME_MAX_JSON_DEPTH). Send a flat JSON object such as {"scene_id": ..., "query": ...}.'
            )
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            return 400, (
                f"The request body is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}. Send a "
                'JSON object such as {"scene_id": "house_000", "query": "a wooden table"}.'
            )
        except (ValueError, RecursionError) as exc:  # pragma: no cover - the checks above come first
            return 400, f"The request body cannot be read as JSON ({exc}). Send a flat JSON object."
        found = first_lone_surrogate(value)
        if found is not None:
            path, _ = found
            return 422, [
                {
                    "loc": ["body", *path],
                    "msg": "contains a lone UTF-16 surrogate escape (such as \\ud800 without its pair), which is not "
                    "text; send valid Unicode (a surrogate pair, or the character itself in UTF-8)",
                    "type": "value_error",
                }
            ]
        return None

    @staticmethod
    async def _refuse(send: Send, status: int, detail: Any) -> None:
        await _send_json(send, status, json.dumps({"detail": detail}, ensure_ascii=True).encode("ascii"))


async def _read_body(receive: Receive, cap: int) -> tuple[bytes, bool] | None:
    """Read a request body until it ends or passes ``cap`` bytes: ``(the bytes read, complete)``, or None when the
    client disconnected. One reader for the body guard and the fast query path."""
    chunks: list[bytes] = []
    size = 0
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            return None
        chunk = message.get("body", b"")
        chunks.append(chunk)
        size += len(chunk)
        if size > cap:
            return b"".join(chunks), False
        if not message.get("more_body", False):
            return b"".join(chunks), True


def _replay(body: bytes, receive: Receive) -> Receive:
    replayed = False

    async def replay() -> Message:
        nonlocal replayed
        if not replayed:
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay


_QUERY_KEYS = frozenset({"scene_id", "query", "top_k", "backend"})
_FAST_BACKENDS = frozenset({"lexicon", "oracle"})


class FastQuery:
    """ASGI layer: answers ``POST /v1/query`` (and ``/query``) itself when the body is a plain valid request for a
    non-LLM backend: orjson in and out, no pydantic, no threadpool, the same answer as the FastAPI route. Anything
    else (an LLM request, any field FastAPI would refuse, a body over the limit) goes on unchanged."""

    PATHS = frozenset({f"{API}/query", "/query"})

    def __init__(self, app: Any, service: Callable[[], FrameService], limits: Callable[[], InputLimits]) -> None:
        self.app = app
        self.service = service
        self.limits = limits

    @staticmethod
    def _valid(req: Any, default_backend: str) -> bool:
        if type(req) is not dict or not req.keys() <= _QUERY_KEYS:
            return False
        sid, q = req.get("scene_id"), req.get("query")
        if type(sid) is not str or type(q) is not str or not 1 <= len(sid) <= 512 or not 1 <= len(q) <= 2000:
            return False
        k = req.get("top_k", 5)
        if k is not None and (type(k) is not int or not 1 <= k <= 1_000_000):
            return False
        backend = req.get("backend")
        return (backend if backend is not None else default_backend) in _FAST_BACKENDS

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") != "POST" or scope.get("path") not in self.PATHS:
            await self.app(scope, receive, send)
            return
        read = await _read_body(receive, self.limits().max_body_bytes)
        if read is None:  # the client went away
            return
        body, complete = read
        if not complete:  # BodyGuard answers 413 with the bytes received so far (and the rest)
            await self.app(scope, _replay(body, receive), send)
            return
        service = self.service()
        try:
            req = _loads(body)
        except ValueError:
            req = None
        if not self._valid(req, service.default_backend):
            await self.app(scope, _replay(body, receive), send)
            return
        top_k = req.get("top_k", 5)
        try:
            out = service.query(req["scene_id"], req["query"], top_k=top_k, backend=req.get("backend"))
        except ServiceError as e:
            await _send_json(send, e.status, _dumps(e.body()))
            return
        await _send_json(send, 200, _dumps(out))


# --------------------------------------------------------------------------------------------------- the app
class FrameApp(FastAPI):
    """FastAPI with the token check and the fast query path in front of everything FastAPI does per request
    (its middleware stack, telemetry hooks): ``TokenGuard(FastQuery(FastAPI))``."""

    _front: Any = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self._front is None or scope["type"] != "http":
            await super().__call__(scope, receive, send)
            return
        await self._front(scope, receive, send)

    async def _fastapi(self, scope: Scope, receive: Receive, send: Send) -> None:
        await super().__call__(scope, receive, send)


class ORJSONResponse(JSONResponse):
    """A JSON response rendered with orjson (the standard library without it)."""

    def render(self, content: Any) -> bytes:
        return _dumps(content)


def _client(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def _add_layers(app: FrameApp) -> None:
    """Put the ASGI layers in front of FastAPI: :class:`BodyGuard` as FastAPI middleware (with the larger body limits
    of writes and batches), ``TokenGuard(FastQuery(...))`` as the app's front; each reads ``app.state`` per request."""

    def write_cap(path: str) -> int | None:
        lim: ServiceLimits = app.state.service.limits
        if path.startswith((f"{API}/scenes", "/scenes")):
            return lim.max_write_body_bytes
        if path in (f"{API}/query/batch", "/query/batch"):
            return max(app.state.input_limits.max_body_bytes, 16_384 * lim.max_batch)
        return None

    app.add_middleware(BodyGuard, limits=lambda: app.state.input_limits, write_cap=write_cap)
    app._front = TokenGuard(
        FastQuery(app._fastapi, service=lambda: app.state.service, limits=lambda: app.state.input_limits),
        token=lambda: app.state.token,
    )


def _add_error_handlers(app: FastAPI) -> None:
    """Answer a :class:`ServiceError` with its status and body (429: with ``Retry-After``), and FastAPI's own 404 and
    405 with a ``detail`` that points to ``GET /`` and ``/docs``."""

    @app.exception_handler(ServiceError)
    async def _service_error(request: Request, exc: ServiceError) -> JSONResponse:
        if exc.status >= 500:
            logger.warning("%s %s: %s", request.method, request.url.path, exc.message)
        headers = {"Retry-After": str(max(1, round(getattr(exc, "retry_after_s", 1))))} if exc.status == 429 else None
        return ORJSONResponse(status_code=exc.status, content=exc.body(), headers=headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail: Any = exc.detail
        where = f"{request.method} {request.url.path}"
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"There is no endpoint {where}. The API is under {API}: GET / lists the endpoints, /docs documents them."
        elif exc.status_code == 405:
            detail = f"{where} is not allowed (the path exists with other methods). GET / lists the endpoints, /docs documents them."
        return ORJSONResponse(status_code=exc.status_code, content={"detail": detail}, headers=exc.headers)


def _add_pages(app: FastAPI) -> None:
    """Add the pages outside the schema: ``/`` (the endpoint list), ``/docs`` (Swagger UI from the package's static
    files) and ``/ui`` (the web page)."""

    @app.get("/", include_in_schema=False)
    def root() -> dict[str, Any]:
        return {
            "service": "frame-retrieval",
            "api": API,
            "docs": "/docs",
            "page": "/ui",
            "endpoints": [f"{m} {p}" for m, p in ENDPOINTS],
        }

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="FRAME retrieval service - API docs",
            swagger_js_url="/static/swagger/swagger-ui-bundle.js",
            swagger_css_url="/static/swagger/swagger-ui.css",
            swagger_favicon_url="/static/swagger/favicon-32x32.png",
        )

    @app.get("/ui", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")


def _read_routes(r: APIRouter, service: FrameService) -> None:
    """Add the read endpoints to ``r``: health, vocabulary, the scene list, one scene, a scene's objects."""

    @r.get("/health", response_model=HealthOut, summary="Status and what is loaded", responses=READ_ERRORS)
    def health() -> dict[str, Any]:
        return service.health()

    @r.get(
        "/vocabulary",
        response_model=VocabularyOut,
        summary="Attributes by family, and which have a probe",
        responses=READ_ERRORS,
    )
    def vocabulary() -> dict[str, Any]:
        return service.vocabulary()

    @r.get("/scenes", response_model=ScenesOut, summary="Scene ids and object counts", responses=READ_ERRORS)
    def scenes() -> dict[str, Any]:
        return service.list_scenes()

    @r.get(
        "/scenes/{scene_id}",
        response_model=SceneOut,
        summary="One scene: rooms, edges, objects with boxes",
        responses=SCENE_ERRORS,
    )
    def get_scene(scene_id: str) -> dict[str, Any]:
        return service.get_scene(scene_id)

    @r.get(
        "/scenes/{scene_id}/objects",
        response_model=ObjectsOut,
        summary="The objects of one scene (short)",
        responses=SCENE_ERRORS,
    )
    def objects(scene_id: str) -> dict[str, Any]:
        return service.objects(scene_id)


def _write_routes(r: APIRouter, service: FrameService) -> None:
    """Add the write endpoints to ``r``: create, replace and delete a scene; add, update and remove objects."""

    @r.post(
        "/scenes",
        response_model=WrittenOut,
        status_code=201,
        summary="Create a scene (409 when it exists)",
        responses=WRITE_ERRORS,
    )
    def create_scene(body: SceneIn) -> dict[str, Any]:
        doc = body.model_dump(exclude={"scene_id"})
        return service.create_scene(body.scene_id, doc, replace=False)

    @r.put("/scenes/{scene_id}", response_model=WrittenOut, summary="Create or replace a scene", responses=WRITE_ERRORS)
    def replace_scene(scene_id: str, body: SceneBody) -> dict[str, Any]:
        return service.create_scene(scene_id, body.model_dump(), replace=True)

    @r.delete("/scenes/{scene_id}", response_model=DeletedOut, summary="Delete a scene", responses=WRITE_ERRORS)
    def delete_scene(scene_id: str) -> dict[str, Any]:
        return service.delete_scene(scene_id)

    @r.post(
        "/scenes/{scene_id}/objects",
        response_model=WrittenOut,
        summary="Add objects (with embeddings)",
        responses=WRITE_ERRORS,
    )
    def add_objects(scene_id: str, body: ObjectsIn) -> dict[str, Any]:
        return service.add_objects(scene_id, [o.model_dump() for o in body.objects])

    @r.put(
        "/scenes/{scene_id}/objects/{object_id}",
        response_model=WrittenOut,
        summary="Update one object (fields; embeddings when given)",
        responses=WRITE_ERRORS,
    )
    def update_object(scene_id: str, object_id: str, body: ObjectFields) -> dict[str, Any]:
        return service.update_object(scene_id, object_id, body.model_dump())

    @r.delete(
        "/scenes/{scene_id}/objects/{object_id}",
        response_model=WrittenOut,
        summary="Remove one object",
        responses=WRITE_ERRORS,
    )
    def remove_object(scene_id: str, object_id: str) -> dict[str, Any]:
        return service.remove_objects(scene_id, [object_id])

    @r.post(
        "/scenes/{scene_id}/objects/remove",
        response_model=WrittenOut,
        summary="Remove several objects",
        responses=WRITE_ERRORS,
    )
    def remove_objects(scene_id: str, body: RemoveObjectsIn) -> dict[str, Any]:
        return service.remove_objects(scene_id, body.object_ids)


async def _maybe_llm(service: FrameService, request: Request, backends: list[str | None], fn: Callable[[], Any]) -> Any:
    """``fn()``; when any of ``backends`` uses the LLM: after the client's rate check, in the threadpool."""
    cost = sum(1 for b in backends if service.uses_llm(b))
    if cost:
        service.check_rate(_client(request), cost)
        return await run_in_threadpool(fn)  # a network call: off the event loop
    return fn()


def _query_routes(r: APIRouter, service: FrameService) -> None:
    """Add the query endpoints to ``r``: decompose, query, batch, search (LLM-backed ones rate-limited per client)."""

    @r.post(
        "/decompose", response_model=DecompositionOut, summary="Query text -> attribute weights", responses=QUERY_ERRORS
    )
    async def decompose(request: Request, body: DecomposeRequest) -> dict[str, Any]:
        dec = await _maybe_llm(service, request, [body.backend], lambda: service.decompose(body.query, body.backend))
        out: dict[str, Any] = dec.to_json()
        return out

    @r.post("/query", response_model=AnswerOut, summary="Rank a scene's objects for a query", responses=QUERY_ERRORS)
    async def query(request: Request, body: QueryRequest) -> dict[str, Any]:
        out: dict[str, Any] = await _maybe_llm(
            service,
            request,
            [body.backend],
            lambda: service.query(body.scene_id, body.query, top_k=body.top_k, backend=body.backend),
        )
        return out

    @r.post("/query/batch", response_model=BatchOut, summary="Several queries in one request", responses=QUERY_ERRORS)
    async def batch(request: Request, body: BatchRequest) -> dict[str, Any]:
        items = [q.model_dump() for q in body.queries]
        out: dict[str, Any] = await _maybe_llm(
            service, request, [q.backend for q in body.queries], lambda: service.batch(items)
        )
        return out

    @r.post(
        "/search", response_model=SearchOut, summary="Rank the objects of every scene together", responses=QUERY_ERRORS
    )
    async def search(request: Request, body: SearchRequest) -> dict[str, Any]:
        out: dict[str, Any] = await _maybe_llm(
            service,
            request,
            [body.backend],
            lambda: service.search(body.query, top_k=body.top_k, scene_ids=body.scene_ids, backend=body.backend),
        )
        return out


def _add_openapi(app: FastAPI) -> None:
    """Make ``app.openapi()`` FastAPI's document (built once) plus the optional bearer-token security scheme."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            from fastapi.openapi.utils import get_openapi

            doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            doc.setdefault("components", {}).setdefault("securitySchemes", {})["bearer"] = {
                "type": "http",
                "scheme": "bearer",
                "description": "The token of frame serve --token (FRAME_SERVICE_TOKEN); none when it has none.",
            }
            doc["security"] = [{"bearer": []}, {}]  # required only when the service has a token
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def build_app(
    service: FrameService,
    limits: InputLimits | None = None,
    *,
    token: str | None = None,
) -> FastAPI:
    """The FastAPI app serving ``service`` (kept in ``app.state.service``).

    Args:
        service: the engine (its :class:`ServiceLimits` bound batches, writes and LLM use).
        limits: request body limits (default :meth:`InputLimits.from_env`); kept in ``app.state.input_limits``.
        token: the bearer token every API request must carry (None: no token); kept in ``app.state.token``.
    """
    from frame_retrieval import __version__

    app = FrameApp(
        title="FRAME retrieval service",
        version=__version__,
        description=(
            "Rank the objects of a scene memory for a natural-language query with FRAME "
            "(factored retrieval via attribute readouts): score(o, q) = Σ_a w_a s_a(o) / Σ_a w_a. "
            "Write scenes and objects (one transaction each); query one scene, a batch, or every scene. "
            "With a token set, send 'Authorization: Bearer TOKEN' (here: the Authorize button)."
        ),
        docs_url=None,
        redoc_url=None,
        default_response_class=ORJSONResponse,
    )
    app.state.service = service
    app.state.input_limits = limits or InputLimits.from_env()
    app.state.token = token or None
    _add_layers(app)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    _add_error_handlers(app)
    _add_pages(app)
    r = APIRouter()  # the API, in this order: reads, writes, queries
    _read_routes(r, service)
    _write_routes(r, service)
    _query_routes(r, service)
    app.include_router(r, prefix=API)
    app.include_router(r, include_in_schema=False)  # the unversioned paths of the first release
    _add_openapi(app)
    return app


#: (method, path) of every API endpoint, for the root document.
ENDPOINTS = [
    ("GET", f"{API}/health"),
    ("GET", f"{API}/vocabulary"),
    ("GET", f"{API}/scenes"),
    ("POST", f"{API}/scenes"),
    ("GET", f"{API}/scenes/{{scene_id}}"),
    ("PUT", f"{API}/scenes/{{scene_id}}"),
    ("DELETE", f"{API}/scenes/{{scene_id}}"),
    ("GET", f"{API}/scenes/{{scene_id}}/objects"),
    ("POST", f"{API}/scenes/{{scene_id}}/objects"),
    ("PUT", f"{API}/scenes/{{scene_id}}/objects/{{object_id}}"),
    ("DELETE", f"{API}/scenes/{{scene_id}}/objects/{{object_id}}"),
    ("POST", f"{API}/scenes/{{scene_id}}/objects/remove"),
    ("POST", f"{API}/decompose"),
    ("POST", f"{API}/query"),
    ("POST", f"{API}/query/batch"),
    ("POST", f"{API}/search"),
]


def create_app(
    memory_dir: str | os.PathLike[str],
    probes_dir: str | os.PathLike[str],
    decomposer: str = "lexicon",
    *,
    llm_config: Mapping[str, Any] | None = None,
    write_caches: bool = False,
    limits: InputLimits | None = None,
    token: str | None = None,
    service_limits: ServiceLimits | None = None,
    refresh_s: float = 0.0,
) -> FastAPI:
    """Open the memory and probes (score caches ensured in RAM) and return the FastAPI app.

    See :class:`frame_retrieval.service.core.FrameService` for the arguments and errors; ``limits`` bound request
    bodies (default :meth:`InputLimits.from_env`); ``token``: the bearer token requests must carry.
    """
    service = FrameService(
        memory_dir,
        probes_dir,
        decomposer,
        llm_config=llm_config,
        write_caches=write_caches,
        limits=service_limits,
        refresh_s=refresh_s,
    )
    return build_app(service, limits, token=token)


__all__ = ["BodyGuard", "FastQuery", "TokenGuard", "build_app", "create_app"]

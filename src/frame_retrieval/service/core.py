"""The service's engine, without any web framework (numpy only): a memory followed in RAM, answers as JSON.

:class:`FrameService` opens a memory (a folder, an SQLite file or a PostgreSQL URL) and a probe set, holds every
scene with its eager score cache ``S_s`` ``[n_objects, n_probe_attributes]`` in RAM, and answers queries through
:func:`frame_retrieval.retrieval.run_query`, the function ``frame query`` and the FRAME methods use.

On a database memory it **follows** the memory: before answering it compares the memory's version counter with the
one it last saw (at most every ``refresh_s`` seconds) and reloads only the scenes whose version moved, so changes
written by another process, another worker or ``frame memory import`` are seen without a restart. It also **writes**:
scenes (create, replace, delete) and objects (add, update, remove), each change one transaction in the store, the
score cache rows of the changed objects computed here and written in that same transaction
(:meth:`frame_retrieval.memory.db.DbStore.change_objects`). A memory folder is served read-only (a write answers
409 saying to ``frame memory import`` it).

Errors (each a :class:`ServiceError` with its HTTP status):
    :class:`UnknownSceneError` / :class:`UnknownObjectError` (404), :class:`RequestFieldError` (422, names the field),
    :class:`ConflictError` (409: the scene exists, the memory is read-only, another writer holds the lock),
    :class:`BackendUnavailableError` (503 / 502), :class:`RateLimitedError` (429).
"""

from __future__ import annotations

import difflib
import logging
import math
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.queries.base import Decomposer, Decomposition
from frame_retrieval.queries.factory import BACKENDS

logger = logging.getLogger(__name__)

#: Longest short caption returned by ``GET /v1/scenes/{id}/objects`` (longer ones are cut with an ellipsis).
SHORT_CAPTION_MAX = 80
#: Decompositions of the lexicon and oracle backends kept per service (they are deterministic).
DECOMPOSITION_CACHE_SIZE = 4096


class ServiceError(Exception):
    """Base class of the errors the service reports to clients; ``status`` is the HTTP status code."""

    status = 500

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def body(self) -> dict[str, Any]:
        """The JSON body of the error answer."""
        return {"detail": self.message}


class UnknownSceneError(ServiceError, KeyError):
    """No scene with this id in the memory (HTTP 404)."""

    status = 404

    def __init__(self, message: str, scene_id: str, close: list[str]) -> None:
        super().__init__(message)
        self.scene_id = scene_id
        self.close = close

    def __str__(self) -> str:  # KeyError would quote the message
        return self.message

    def body(self) -> dict[str, Any]:
        return {"detail": self.message, "scene_id": self.scene_id, "close": self.close}


class UnknownObjectError(ServiceError, KeyError):
    """No object with this id in the scene (HTTP 404)."""

    status = 404

    def __init__(self, message: str, scene_id: str, object_ids: list[str]) -> None:
        super().__init__(message)
        self.scene_id = scene_id
        self.object_ids = object_ids

    def __str__(self) -> str:
        return self.message

    def body(self) -> dict[str, Any]:
        return {"detail": self.message, "scene_id": self.scene_id, "object_ids": self.object_ids}


class RequestFieldError(ServiceError, ValueError):
    """A request field has a value that is not allowed (HTTP 422); ``field`` names it (e.g. ``"backend"``)."""

    status = 422

    def __init__(self, field: str | Sequence[str | int], message: str) -> None:
        super().__init__(message)
        self.field = field
        self.loc: list[str | int] = [field] if isinstance(field, str) else list(field)

    def body(self) -> dict[str, Any]:
        return {"detail": [{"loc": ["body", *self.loc], "msg": self.message, "type": "value_error"}]}


class ConflictError(ServiceError):
    """The change cannot be made in the memory's present state (HTTP 409): the scene exists already, the memory is a
    read-only folder, or another writer held the lock too long."""

    status = 409


class BackendUnavailableError(ServiceError, RuntimeError):
    """The decomposer backend is not configured (HTTP 503) or failed to answer (HTTP 502)."""

    def __init__(self, message: str, status: int = 503) -> None:
        super().__init__(message)
        self.status = status


class RateLimitedError(ServiceError):
    """Too many LLM-backed requests from one client (HTTP 429); ``retry_after_s`` says when to try again."""

    status = 429

    def __init__(self, message: str, retry_after_s: float) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s

    def body(self) -> dict[str, Any]:
        return {"detail": self.message, "retry_after_s": round(self.retry_after_s, 3)}


@dataclass(frozen=True)
class ServiceLimits:
    """What one request may ask, and how hard LLM-backed requests may be used (validated on construction).

    Attributes:
        max_batch: queries in one ``POST /v1/query/batch``.
        max_objects: objects in one write (a scene created or replaced, objects added or removed).
        max_write_body_bytes: body bytes of a write request (objects carry embeddings, so more than a query).
        llm_per_minute: LLM-backed requests (``backend: "llm"``) per client and minute (a token bucket).
        llm_burst: how many of them a client may send at once.
        llm_cache_entries: the most distinct LLM decompositions the service adds to the on-disk cache; past it
            answers are still given but no longer stored (0: never store).
    """

    max_batch: int = 64
    max_objects: int = 5000
    max_write_body_bytes: int = 64 * 1024 * 1024
    llm_per_minute: float = 30.0
    llm_burst: int = 5
    llm_cache_entries: int = 10_000

    def __post_init__(self) -> None:
        for name in ("max_batch", "max_objects", "max_write_body_bytes", "llm_burst"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ServiceLimits.{name} must be a positive integer; got {v!r}.")
        if not isinstance(self.llm_cache_entries, int) or self.llm_cache_entries < 0:
            raise ValueError(f"ServiceLimits.llm_cache_entries must be an integer >= 0; got {self.llm_cache_entries!r}.")
        if not (isinstance(self.llm_per_minute, int | float) and math.isfinite(self.llm_per_minute)
                and self.llm_per_minute > 0):
            raise ValueError(f"ServiceLimits.llm_per_minute must be a positive number; got {self.llm_per_minute!r}.")


class RateLimiter:
    """A token bucket per client: ``burst`` requests at once, refilled at ``per_minute`` per minute (thread-safe).

    At most ``max_clients`` buckets are kept (the least recently used is forgotten), so a flood of client addresses
    cannot grow memory without bound.
    """

    def __init__(self, per_minute: float, burst: int, max_clients: int = 10_000,
                 clock: Any = time.monotonic) -> None:
        self.rate = per_minute / 60.0
        self.burst = float(burst)
        self.max_clients = max_clients
        self.clock = clock
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()
        self._lock = threading.Lock()

    def take(self, client: str, cost: int = 1) -> float:
        """Spend ``cost`` requests of ``client``: 0.0 when allowed, else the seconds until they are available
        (infinite when ``cost`` exceeds the burst)."""
        now = self.clock()
        with self._lock:
            tokens, last = self._buckets.pop(client, (self.burst, now))
            tokens = min(self.burst, tokens + (now - last) * self.rate)
            wait = 0.0
            if tokens >= cost:
                tokens -= cost
            else:
                wait = (cost - tokens) / self.rate if cost <= self.burst else math.inf
            self._buckets[client] = (tokens, now)
            while len(self._buckets) > self.max_clients:
                self._buckets.popitem(last=False)
        return wait


class CappedCache:
    """Wraps the LLM decomposer's on-disk answer cache: reads as before, stores at most ``cap`` new entries."""

    def __init__(self, inner: Any, cap: int) -> None:
        self.inner = inner
        self.cap = cap
        self.added = 0
        self.refused = 0
        self._lock = threading.Lock()

    def get(self, key: str) -> Any:
        return self.inner.get(key)

    def put(self, key: str, value: Any) -> Any:
        with self._lock:
            if self.added >= self.cap:
                self.refused += 1
                return None
            self.added += 1
        return self.inner.put(key, value)

    def __contains__(self, key: str) -> bool:
        return key in self.inner


def _short(text: str, limit: int = SHORT_CAPTION_MAX) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1].rstrip() + "…"


@dataclass
class SceneState:
    """A scene as the service holds it: the scene, its score matrix ``S`` ``[n_objects, n_probe_attributes]``
    (float32), the store's version of the scene (0 for a folder) and where the cache came from."""

    scene: Scene
    S: np.ndarray
    version: int
    origin: str  # "disk" (a valid stored cache) or "computed" (in RAM)
    plan: dict[str, Any] | None = None
    ids: list[str] | None = None  # scene.object_ids, kept (the scene is not changed in place)


def _need_arrays(input_kind: str) -> tuple[str, ...]:
    from frame_retrieval.probes.inputs import INPUT_KINDS

    return tuple(INPUT_KINDS[input_kind][1])


class FrameService:
    """A memory and a probe set held in RAM, answering FRAME queries and writing changes (the engine of ``frame serve``).

    Args:
        memory_dir: a memory: a folder (``memory.json`` + ``scenes/``, served read-only), an SQLite file or a
            ``postgresql://`` URL, see :func:`frame_retrieval.memory.db.open_store`.
        probes_dir: a probe directory written by ``frame probes train`` (:meth:`frame_retrieval.probes.ProbeSet.load`).
        decomposer: the default decomposer backend (``"lexicon"``, ``"target"``, ``"llm"`` or ``"oracle"``); a request may name another.
        llm_config: keyword arguments for the ``llm`` backend (``base_url``, ``model``, ``timeout_s``, ``cache_dir``,
            ...); by default it reads ``FRAME_LLM_BASE_URL`` / ``FRAME_LLM_MODEL`` / ``FRAME_LLM_API_KEY``.
        write_caches: store the score caches the service computes (scenes without a valid cache) in the memory
            (database memories only; off by default: they live in RAM).
        refresh_s: at most this often (seconds) the memory's version counter is read to notice changes made by
            other processes (0: before every request). Changes made through this service are seen at once.
        limits: :class:`ServiceLimits` (batch size, objects per write, LLM rate and cache cap).

    Raises:
        FileNotFoundError, frame_retrieval.memory.MemoryFormatError, ValueError: the memory or probes cannot be read,
            the default backend is unknown, or the probes do not fit the memory's arrays.
    """

    def __init__(
        self,
        memory_dir: str | os.PathLike[str],
        probes_dir: str | os.PathLike[str],
        decomposer: str = "lexicon",
        *,
        llm_config: Mapping[str, Any] | None = None,
        write_caches: bool = False,
        progress: bool = True,
        refresh_s: float = 0.0,
        limits: ServiceLimits | None = None,
    ) -> None:
        from frame_retrieval.memory.db import DbStore, is_memory, memory_location, open_reader
        from frame_retrieval.probes.model import ProbeSet

        self.default_backend = self._check_backend(decomposer, field="decomposer")
        self.llm_config = dict(llm_config or {})
        self.memory_dir = memory_location(memory_dir)
        self.probes_dir = Path(probes_dir)
        if not (isinstance(refresh_s, int | float) and math.isfinite(refresh_s) and refresh_s >= 0):
            raise ValueError(f"refresh_s must be a number of seconds >= 0; got {refresh_s!r}.")
        self.refresh_s = float(refresh_s)
        self.limits = limits or ServiceLimits()
        if not is_memory(self.memory_dir):
            raise FileNotFoundError(
                f"{str(self.memory_dir)!r} is not a memory root (no memory.json or memory.db, not an SQLite file). "
                "Point --memory at a folder made by `frame world build` or `frame import ...`, an SQLite memory "
                "(`frame memory import`) or a postgresql:// URL."
            )
        self.store = open_reader(self.memory_dir)
        self.writable = isinstance(self.store, DbStore)
        self.probes = ProbeSet.load(self.probes_dir)
        self.write_caches = bool(write_caches)
        self._lock = threading.RLock()  # one store connection: every store call and state change under it
        self._decomposers: dict[str, Decomposer] = {}
        self._dec_cache: OrderedDict[tuple[str, str], Decomposition] = OrderedDict()
        self._states: dict[str, SceneState] = {}
        self._seen_version: int | None = None
        self._checked_at = 0.0
        self.llm_cache: CappedCache | None = None
        self.rate_limiter = RateLimiter(self.limits.llm_per_minute, self.limits.llm_burst)
        self.reloads = 0
        self._load_all(progress)

    # ------------------------------------------------------------------ loading and following the memory
    def _prepare(self, scene: Scene, version: int, write: bool) -> SceneState:
        """The in-RAM state of ``scene``: its valid score cache (the stored one, or computed here)."""
        from frame_retrieval.probes.cache import cache_name, cache_status, ensure_cache

        status = cache_status(scene, self.probes)
        try:
            S = ensure_cache(scene, self.probes)
        except KeyError as e:
            raise ValueError(
                f"{e.args[0] if e.args else e} The probes in {str(self.probes_dir)!r} (input "
                f"{self.probes.input_kind!r}) do not fit this memory; use probes trained for it."
            ) from None
        origin = "disk" if status == "valid" else "computed"
        if origin == "computed" and write and self.write_caches and self.writable:
            name = cache_name(self.probes)
            self.store.update_cache(scene.scene_id, name, scene.meta["caches"][name], S)  # type: ignore[union-attr]
            version = self.store.scene_version(scene.scene_id)  # type: ignore[union-attr]
        return SceneState(scene=scene, S=S, version=version, origin=origin, ids=scene.object_ids)

    def _load_all(self, progress: bool) -> None:
        from frame_retrieval.memory.db import DbStore

        store = self.store
        with self._lock:
            if isinstance(store, DbStore):
                self._seen_version = store.version()
                states = {}
                for sid, _ in store.scene_versions():
                    scene, version = store.load_with_version(sid)
                    states[sid] = self._prepare(scene, version, write=True)
                self._states = states
            else:
                self._states = {s.scene_id: self._prepare(s, 0, write=False)
                                for s in store.iter_scenes(progress=progress)}
                to_save = [st.scene for st in self._states.values() if st.origin == "computed"]
                if self.write_caches and to_save:  # a folder: the one write it takes, at startup
                    store.save_many(to_save, progress=progress)
                    logger.info("wrote score caches of %d scene(s) back to %s", len(to_save), self.memory_dir)
            self._checked_at = time.monotonic()
        n_computed = sum(1 for s in self._states.values() if s.origin == "computed")
        logger.info(
            "loaded %d scene(s), %d probes (%s); %d cache(s) computed in RAM",
            len(self._states), self.probes.n_attributes, self.probes.hash[:12], n_computed,
        )

    def sync(self, force: bool = False) -> None:
        """Notice changes other processes made to a database memory: when the memory's version moved, reload the
        scenes whose version moved and forget the removed ones (at most every ``refresh_s`` seconds; skipped while
        this service's own write holds the store, which syncs when it commits)."""
        from frame_retrieval.memory.db import DbStore

        store = self.store
        if not isinstance(store, DbStore):
            return
        now = time.monotonic()
        if not force and self.refresh_s and now - self._checked_at < self.refresh_s:
            return
        # a write of this service in progress (another thread) syncs when it commits: answer from the state held now
        # instead of waiting for it (a query never waits for a write)
        if not self._lock.acquire(blocking=force):
            return
        try:
            self._sync(store, now)
        finally:
            self._lock.release()

    def _sync(self, store: Any, now: float) -> None:
        """:meth:`sync`'s work, with the lock held."""
        version = store.version()
        self._checked_at = now
        if version == self._seen_version:
            return
        states: dict[str, SceneState] = {}
        for sid, scene_version in store.scene_versions():
            held = self._states.get(sid)
            if held is None or held.version != scene_version:
                try:
                    scene, scene_version = store.load_with_version(sid)
                except KeyError:  # removed meanwhile: the next sync lists the memory again
                    continue
                held = self._prepare(scene, scene_version, write=True)
                self.reloads += 1
            states[sid] = held
        self._states = states
        self._seen_version = version

    @property
    def scenes(self) -> dict[str, Scene]:
        """scene id -> the scene held in RAM (read-only view, memory order)."""
        return {sid: st.scene for sid, st in self._states.items()}

    @property
    def cache_origin(self) -> dict[str, str]:
        """scene id -> ``"disk"`` (a valid stored cache) or ``"computed"`` (in RAM)."""
        return {sid: st.origin for sid, st in self._states.items()}

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _check_backend(name: str, field: str = "backend") -> str:
        if name in BACKENDS:
            return name
        close = difflib.get_close_matches(str(name), BACKENDS, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise RequestFieldError(field, f"Unknown decomposer backend {name!r}.{hint} Allowed: {', '.join(BACKENDS)}.")

    def _unknown_scene(self, scene_id: str) -> UnknownSceneError:
        # the three most similar ids, ties in memory order (difflib.get_close_matches breaks them by the reversed
        # string, so 'house_00' got 'house_020', 'house_010', 'house_009' before 'house_000')
        matcher = difflib.SequenceMatcher(b=str(scene_id))
        scored = []
        for i, sid in enumerate(self._states):
            matcher.set_seq1(sid)
            if matcher.real_quick_ratio() >= 0.5 and matcher.quick_ratio() >= 0.5 and matcher.ratio() >= 0.5:
                scored.append((-matcher.ratio(), i, sid))
        close = [sid for _, _, sid in sorted(scored)[:3]]
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        return UnknownSceneError(
            f"Unknown scene {scene_id!r}.{hint} The memory has {len(self._states)} scene(s); GET /v1/scenes lists them.",
            scene_id,
            close,
        )

    def state(self, scene_id: str) -> SceneState:
        """The held state of ``scene_id``; :class:`UnknownSceneError` (with close ids) when absent."""
        st = self._states.get(scene_id)
        if st is None:
            raise self._unknown_scene(scene_id)
        return st

    def scene(self, scene_id: str) -> Scene:
        """The loaded scene ``scene_id``; :class:`UnknownSceneError` (with close ids) when absent."""
        return self.state(scene_id).scene

    def decomposer(self, backend: str | None = None) -> Decomposer:
        """The decomposer of ``backend`` (default: the service's), built once and reused."""
        from frame_retrieval.llm import LLMConfigError
        from frame_retrieval.queries.factory import get_decomposer

        name = self._check_backend(backend if backend is not None else self.default_backend)
        with self._lock:
            if name not in self._decomposers:
                config = self.llm_config if name == "llm" else {}
                try:
                    dec = get_decomposer(name, **config)
                except LLMConfigError as e:
                    raise BackendUnavailableError(f"The llm backend is not available: {e}", status=503) from None
                inner = getattr(dec, "cache", None)
                if name == "llm" and inner is not None:
                    self.llm_cache = CappedCache(inner, self.limits.llm_cache_entries)
                    dec.cache = self.llm_cache  # type: ignore[attr-defined]
                self._decomposers[name] = dec
            return self._decomposers[name]

    def uses_llm(self, backend: str | None) -> bool:
        """Whether a request with ``backend`` goes to the LLM (and so counts against the client's rate)."""
        return (backend if backend is not None else self.default_backend) == "llm"

    def check_rate(self, client: str, cost: int = 1) -> None:
        """Spend ``cost`` LLM-backed requests of ``client`` (a batch costs one per LLM query);
        :class:`RateLimitedError` (429) when over the limit."""
        wait = self.rate_limiter.take(client, cost)
        if math.isinf(wait):
            raise RateLimitedError(
                f"This request asks for {cost} LLM decompositions; one client may send at most "
                f"{self.limits.llm_burst} at once. Split the batch, or use backend 'lexicon'.", 60.0)
        if wait > 0:
            raise RateLimitedError(
                f"Too many LLM-backed requests from {client}: the limit is {self.limits.llm_per_minute:g} per minute "
                f"(bursts of {self.limits.llm_burst}). Retry in {wait:.1f} s, or use backend 'lexicon', which has no "
                "limit.",
                wait,
            )

    # ------------------------------------------------------------------ reading
    def health(self) -> dict[str, Any]:
        """Liveness and what is loaded: scene/object counts, probe hash and input kind, default backend, store."""
        from frame_retrieval import __version__

        self.sync()
        states = list(self._states.values())
        return {
            "status": "ok",
            "version": __version__,
            "api": "v1",
            "n_scenes": len(states),
            "n_objects": sum(s.scene.n_objects for s in states),
            "probes": {
                "hash": self.probes.hash,
                "input_kind": self.probes.input_kind,
                "n_attributes": self.probes.n_attributes,
            },
            "caches": {
                "from_disk": sum(1 for s in states if s.origin == "disk"),
                "computed": sum(1 for s in states if s.origin == "computed"),
            },
            "store": {"engine": getattr(self.store, "engine", "folder"), "writable": self.writable,
                      "memory_version": self._seen_version},
            "default_backend": self.default_backend,
            "backends": list(BACKENDS),
        }

    def list_scenes(self) -> dict[str, Any]:
        """``{"scenes": [{"scene_id", "n_objects", "n_rooms"}, ...]}`` in memory order."""
        self.sync()
        return {
            "scenes": [
                {"scene_id": sid, "n_objects": s.scene.n_objects, "n_rooms": len(s.scene.rooms)}
                for sid, s in self._states.items()
            ]
        }

    def objects(self, scene_id: str) -> dict[str, Any]:
        """``{"scene_id", "n_objects", "objects": [{"object_id", "row", "category", "short_caption", "room"}]}``."""
        self.sync()
        scene = self.scene(scene_id)
        return {
            "scene_id": scene.scene_id,
            "n_objects": scene.n_objects,
            "objects": [
                {
                    "object_id": o.object_id,
                    "row": i,
                    "category": o.category,
                    "short_caption": _short(o.short_caption or o.caption),
                    "room": o.room,
                }
                for i, o in enumerate(scene.objects)
            ],
        }

    def get_scene(self, scene_id: str) -> dict[str, Any]:
        """One scene without its embeddings: rooms, edges, and every object with its box (centre and size in metres,
        z up) and captions; what the web page draws its plan from. Computed once per scene version."""
        self.sync()
        st = self.state(scene_id)
        if st.plan is None:
            s = st.scene
            st.plan = {
                "scene_id": s.scene_id,
                "version": st.version,
                "n_objects": s.n_objects,
                "rooms": [{"room_id": r.room_id, "room_type": r.room_type} for r in s.rooms],
                "edges": [[e.subject, e.relation, e.object] for e in s.edges],
                "arrays": {k: int(a.shape[1]) for k, a in s.arrays.items() if not k.startswith("cache.")},
                "objects": [
                    {"object_id": o.object_id, "row": i, "category": o.category, "room": o.room,
                     "center": [float(v) for v in o.center], "size": [float(v) for v in o.size],
                     "short_caption": _short(o.short_caption or o.caption), "caption": o.caption}
                    for i, o in enumerate(s.objects)
                ],
            }
        return st.plan

    def vocabulary(self) -> dict[str, Any]:
        """The attribute vocabulary by family, and which attributes have a probe (those a query can rank by)."""
        from frame_retrieval.vocab import ATTRIBUTES, FAMILIES

        probed = set(self.probes.attributes)
        return {
            "n_attributes": len(ATTRIBUTES),
            "families": {fam: list(attrs) for fam, attrs in FAMILIES.items()},
            "probed": [a for a in ATTRIBUTES if a in probed],
            "unprobed": {a: self.probes.skipped.get(a, "no probe") for a in ATTRIBUTES if a not in probed},
        }

    def decompose(self, query: str, backend: str | None = None) -> Decomposition:
        """Decompose ``query`` with ``backend`` (default: the service's); lexicon and oracle answers are kept."""
        from frame_retrieval.llm import LLMError

        name = self._check_backend(backend if backend is not None else self.default_backend)
        key = (name, query)
        if name != "llm":
            hit = self._dec_cache.get(key)
            if hit is not None:
                return hit
        dec = self.decomposer(name)
        try:
            out = dec.decompose(query)
        except LLMError as e:
            raise BackendUnavailableError(f"The llm backend failed to decompose the query: {e}", status=502) from None
        except ValueError as e:  # e.g. the oracle's unknown composition name
            raise RequestFieldError("query", str(e)) from None
        if name != "llm":
            with self._lock:
                self._dec_cache[key] = out
                while len(self._dec_cache) > DECOMPOSITION_CACHE_SIZE:
                    self._dec_cache.popitem(last=False)
        return out

    def run(self, scene_id: str, query: str, top_k: int | None = 5, backend: str | None = None) -> Any:
        """:func:`frame_retrieval.retrieval.run_query` on the held scene (its cache ``S`` in RAM)."""
        from frame_retrieval.retrieval import run_query

        if top_k is not None and (isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1):
            raise RequestFieldError("top_k", f"top_k must be a positive integer; got {top_k!r}.")
        self.sync()
        st = self.state(scene_id)
        decomposition = self.decompose(query, backend)
        return run_query(st.scene, self.probes, query, None, top_k=top_k, scores=st.S, decomposition=decomposition,
                         object_ids=st.ids)

    def answer(self, scene_id: str, query: str, top_k: int | None = 5, backend: str | None = None) -> tuple[Any, Any]:
        """(answer, decomposition): the same answer as ``frame query`` (:func:`frame_retrieval.retrieval.run_query`)."""
        run = self.run(scene_id, query, top_k=top_k, backend=backend)
        return run.answer, run.decomposition

    def query(self, scene_id: str, query: str, top_k: int | None = 5, backend: str | None = None) -> dict[str, Any]:
        """``POST /v1/query``: :meth:`Answer.to_json` plus ``"query"``, ``"top_k"`` and ``"decomposition"``."""
        run = self.run(scene_id, query, top_k=top_k, backend=backend)
        out: dict[str, Any] = run.answer.to_json()
        out["query"] = query
        out["top_k"] = top_k
        out["decomposition"] = run.decomposition_json()
        return out

    def batch(self, items: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """``POST /v1/query/batch``: several queries, each answered as by :meth:`query` or with its error.

        Returns ``{"results": [{"status": 200, "answer": {...}} | {"status": 404, "error": {...}}, ...]}`` in order.
        """
        if len(items) > self.limits.max_batch:
            raise RequestFieldError("queries", f"A batch holds at most {self.limits.max_batch} queries; got "
                                    f"{len(items)}. Split it into several requests.")
        results: list[dict[str, Any]] = []
        for item in items:
            try:
                results.append({"status": 200, "answer": self.query(
                    item["scene_id"], item["query"], top_k=item.get("top_k", 5), backend=item.get("backend"))})
            except ServiceError as e:
                results.append({"status": e.status, "error": e.body()})
        return {"results": results}

    def search(self, query: str, top_k: int | None = 5, scene_ids: Sequence[str] | None = None,
               backend: str | None = None) -> dict[str, Any]:
        """``POST /v1/search``: rank the objects of every held scene (or of ``scene_ids``) together
        (:func:`frame_retrieval.search.search_scores`, as ``frame search``)."""
        from dataclasses import replace

        from frame_retrieval.retrieval import carried_note, decomposition_json
        from frame_retrieval.search import search_scores

        if top_k is not None and (isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1):
            raise RequestFieldError("top_k", f"top_k must be a positive integer; got {top_k!r}.")
        self.sync()
        states = self._states
        if scene_ids is None:
            chosen = list(states.values())
        else:
            ids = list(dict.fromkeys(scene_ids))
            if not ids:
                raise RequestFieldError("scene_ids", "scene_ids names no scene; leave it out to search every scene.")
            chosen = [self.state(sid) for sid in ids]
        decomposition = self.decompose(query, backend)
        parts = [(st.scene.scene_id, st.ids or st.scene.object_ids, st.S) for st in chosen]
        answer = search_scores(parts, self.probes.attributes, decomposition, top_k=top_k)
        answer = replace(answer, note=carried_note(answer.note, bool(answer.hits), decomposition))
        out = answer.to_json()
        out["query"] = query
        out["top_k"] = top_k
        out["decomposition"] = decomposition_json(decomposition)
        return out

    # ------------------------------------------------------------------ writing
    def _store(self) -> Any:
        if not self.writable:
            raise ConflictError(
                f"The memory {str(self.memory_dir)!r} is a folder (JSON + safetensors), which this service serves "
                "read-only. To write through the service, move it into a database and serve that: `frame memory "
                f"import {self.memory_dir} memory.db`, then `frame serve --memory memory.db ...`."
            )
        return self.store

    def _write(self, fn: Any) -> Any:
        """Run one store change (under the lock), mapping store errors to client errors; then follow the memory."""
        from frame_retrieval.memory.db import MemoryBusyError
        from frame_retrieval.memory.store import MemoryFormatError

        store = self._store()
        with self._lock:
            try:
                out = fn(store)
            except MemoryBusyError as e:
                raise ConflictError(str(e)) from None
            except KeyError as e:
                if isinstance(e, ServiceError):
                    raise
                raise ConflictError(f"The memory changed while this change was made ({e.args[0] if e.args else e}); "
                                    "nothing was written. Read the scene again (GET /v1/scenes/{scene_id}) and retry.") \
                    from None
            except (MemoryFormatError, ValueError) as e:
                if isinstance(e, ServiceError):
                    raise
                raise RequestFieldError([], str(e)) from None
            self.sync(force=True)
        return out

    def _node(self, obj: Mapping[str, Any]) -> ObjectNode:
        return ObjectNode(
            object_id=obj["object_id"], asset_id=obj.get("asset_id") or "", category=obj.get("category") or "",
            labels=dict(obj.get("labels") or {}), center=tuple(obj.get("center") or (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
            size=tuple(obj.get("size") or (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
            room=obj.get("room"), caption=obj.get("caption") or "", short_caption=obj.get("short_caption") or "",
            extra=dict(obj.get("extra") or {}),
        )

    def _embedding_rows(
        self, objects: Sequence[Mapping[str, Any]], dims: Mapping[str, int] | None, loc: str
    ) -> dict[str, np.ndarray]:
        """The embeddings of ``objects`` as arrays ``{name: [len(objects), d]}``, checked: the same names for every
        object, the scene's names and dimensions (``dims``; None for a scene without objects, then the probes'
        inputs must be there), finite values."""
        need = _need_arrays(self.probes.input_kind)
        names: list[str] | None = None
        for i, obj in enumerate(objects):
            emb = obj.get("embeddings") or {}
            have = sorted(emb)
            if names is None:
                names = have
            if have != names:
                raise RequestFieldError([loc, i, "embeddings"], f"Object {i} has embeddings {have}, object 0 has "
                                        f"{names}; give every object the same embeddings.")
        names = names or []
        if dims is not None:
            want = sorted(dims)
            if names != want:
                raise RequestFieldError([loc, 0, "embeddings"], f"This scene's objects have embeddings {want} "
                                        f"(dimensions {dict(dims)}); got {names}. Give exactly these.")
        else:
            missing = [n for n in need if n not in names]
            if missing:
                raise RequestFieldError([loc, 0, "embeddings"], f"The probes (input {self.probes.input_kind!r}) "
                                        f"read embeddings {list(need)}; {missing} missing. Give them for every object.")
        rows: dict[str, np.ndarray] = {}
        for name in names:
            lengths = {len(obj["embeddings"][name]) for obj in objects}
            if len(lengths) != 1:
                raise RequestFieldError([loc, 0, "embeddings", name], f"Embeddings {name!r} have lengths "
                                        f"{sorted(lengths)}; every object needs the same dimension.")
            d = lengths.pop()
            if dims is not None and d != dims[name]:
                raise RequestFieldError([loc, 0, "embeddings", name], f"Embedding {name!r} has dimension {d}; this "
                                        f"scene's {name!r} embeddings have {dims[name]}.")
            try:
                with np.errstate(over="ignore"):  # beyond float32: inf, refused just below
                    block = np.array([obj["embeddings"][name] for obj in objects], dtype=np.float64).astype(
                        np.float32).reshape(len(objects), d)
            except (TypeError, ValueError, OverflowError):
                raise RequestFieldError([loc, 0, "embeddings", name], f"Embedding {name!r} must be a list of numbers.") \
                    from None
            bad = np.flatnonzero(~np.isfinite(block).all(axis=1))
            if bad.size:
                raise RequestFieldError([loc, int(bad[0]), "embeddings", name], f"Embedding {name!r} of object "
                                        f"{int(bad[0])} holds a value that is not a finite float32 (NaN, inf or "
                                        "beyond ±3.4e38); send finite numbers.")
            rows[name] = block
        if dims is None:
            self._check_input_dim(rows, [loc, 0, "embeddings"])
        return rows

    def _check_input_dim(self, rows: Mapping[str, np.ndarray], loc: list[str | int]) -> None:
        need = _need_arrays(self.probes.input_kind)
        d = sum(int(rows[n].shape[1]) for n in need)
        if d != self.probes.input_dim:
            dims = {n: int(rows[n].shape[1]) for n in need}
            raise RequestFieldError(loc, f"The probes (input {self.probes.input_kind!r}) read {self.probes.input_dim} "
                                    f"numbers per object; the embeddings {dims} give {d}.")

    def _probe_rows(self, nodes: Sequence[ObjectNode], rows: Mapping[str, np.ndarray]) -> np.ndarray:
        """Probe scores ``[len(nodes), n_probe_attributes]`` of new or changed objects."""
        from frame_retrieval.probes.inputs import inputs_from_arrays

        if not nodes:
            return np.zeros((0, self.probes.n_attributes), np.float32)
        X = inputs_from_arrays(dict(rows), self.probes.input_kind)
        return np.ascontiguousarray(self.probes.predict(X), dtype=np.float32)

    def _scene_from_doc(self, scene_id: str, doc: Mapping[str, Any]) -> Scene:
        from frame_retrieval.probes.cache import ensure_cache

        objects = list(doc.get("objects") or [])
        if len(objects) > self.limits.max_objects:
            raise RequestFieldError("objects", f"A write holds at most {self.limits.max_objects} objects; got "
                                    f"{len(objects)}. Create the scene, then add objects in several requests.")
        rows = self._embedding_rows(objects, None, "objects") if objects else {}
        scene = Scene(
            scene_id=scene_id,
            objects=[self._node(o) for o in objects],
            arrays=rows,
            edges=[Edge(*e) for e in doc.get("edges") or []],
            rooms=[Room(r["room_id"], r["room_type"]) for r in doc.get("rooms") or []],
            meta=dict(doc.get("meta") or {}),
        )
        if objects:
            ensure_cache(scene, self.probes)  # stored with the scene: one transaction
        return scene

    def create_scene(self, scene_id: str, doc: Mapping[str, Any], replace: bool = False) -> dict[str, Any]:
        """``POST /v1/scenes`` (``replace=False``: 409 when it exists) or ``PUT /v1/scenes/{id}`` (create or replace).

        ``doc``: ``{"rooms": [...], "objects": [{"object_id", "category", "center", "size", "embeddings": {...},
        ...}], "edges": [[subject, relation, object]], "meta": {...}}``. The scene and its score cache are stored
        in one transaction. Returns ``{"scene_id", "n_objects", "version", "created"}``."""
        self._store()
        scene = self._scene_from_doc(scene_id, doc)

        def write(store: Any) -> bool:
            exists = scene_id in store
            if exists and not replace:
                raise ConflictError(f"Scene {scene_id!r} exists already. Replace it with PUT /v1/scenes/{scene_id}, "
                                    "or choose another scene_id.")
            store.save(scene)
            return not exists

        created = self._write(write)
        st = self.state(scene_id)
        return {"scene_id": scene_id, "n_objects": st.scene.n_objects, "version": st.version, "created": created}

    def delete_scene(self, scene_id: str) -> dict[str, Any]:
        """``DELETE /v1/scenes/{id}``: remove the scene (one transaction)."""
        self._store()
        self.sync()
        self.state(scene_id)  # 404 with close ids

        def write(store: Any) -> None:
            try:
                store.remove(scene_id)
            except KeyError:
                raise self._unknown_scene(scene_id) from None

        self._write(write)
        return {"scene_id": scene_id, "deleted": True}

    def _changed(self, scene_id: str, fn: Any) -> dict[str, Any]:
        self._write(fn)
        st = self.state(scene_id)
        return {"scene_id": scene_id, "n_objects": st.scene.n_objects, "version": st.version}

    def _cache_plan(self, scene: Scene) -> tuple[str, list[str]]:
        """This service's cache name and the other probe sets' caches, which a change drops (they would no longer
        cover every object and cannot be computed here)."""
        from frame_retrieval.probes.cache import cache_name

        name = cache_name(self.probes)
        others = [k for k in scene.arrays if k.startswith("cache.") and k != name]
        return name, others

    def _ensure_stored_cache(self, store: Any, scene: Scene) -> Scene:
        """Store this service's cache of ``scene`` when the stored scene lacks a valid one (before a change that
        writes only the changed rows)."""
        from frame_retrieval.probes.cache import cache_name, cache_status, ensure_cache

        stored = store.load(scene.scene_id)
        if cache_status(stored, self.probes) != "valid":
            S = ensure_cache(stored, self.probes)
            name = cache_name(self.probes)
            store.update_cache(stored.scene_id, name, stored.meta["caches"][name], S)
            stored = store.load(scene.scene_id)
        out: Scene = stored
        return out

    def _info(self, name: str) -> dict[str, Any]:
        """The cache's meta entry (``DbStore.change_objects`` fills in ``object_ids`` inside its transaction)."""
        return {"attributes": list(self.probes.attributes), "input": self.probes.input_kind,
                "probes_hash": self.probes.hash}

    def add_objects(self, scene_id: str, objects: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """``POST /v1/scenes/{id}/objects``: append objects (embeddings checked; their score rows computed and
        stored with them, one transaction)."""
        self._store()
        if len(objects) > self.limits.max_objects:
            raise RequestFieldError("objects", f"A write holds at most {self.limits.max_objects} objects; got "
                                    f"{len(objects)}. Send them in several requests.")
        self.sync()
        held = self.scene(scene_id)
        ids = [o["object_id"] for o in objects]
        dup = sorted({i for i in ids if ids.count(i) > 1} | (set(ids) & set(held.object_ids)))
        if dup:
            raise RequestFieldError(["objects", ids.index(dup[0]), "object_id"], f"Object id(s) {dup} are already in "
                                    f"scene {scene_id!r} or given twice; object ids are unique in a scene (update an "
                                    f"object with PUT /v1/scenes/{scene_id}/objects/{{object_id}}).")
        dims = {k: int(a.shape[1]) for k, a in held.arrays.items() if not k.startswith("cache.")} if held.objects else None
        rows = self._embedding_rows(objects, dims, "objects")
        nodes = [self._node(o) for o in objects]
        scores = self._probe_rows(nodes, rows)

        def write(store: Any) -> None:
            scene = self._ensure_stored_cache(store, held) if held.objects else store.load(scene_id)
            name, others = self._cache_plan(scene)
            rows_all = {**rows, name: scores}
            store.change_objects(scene_id, add=nodes, rows=rows_all, drop_arrays=others,
                                 caches={name: self._info(name)})

        return self._changed(scene_id, write)

    def update_object(self, scene_id: str, object_id: str, obj: Mapping[str, Any]) -> dict[str, Any]:
        """``PUT /v1/scenes/{id}/objects/{object_id}``: replace one object's fields and, when given, its embeddings
        (its score row recomputed); one transaction."""
        self._store()
        self.sync()
        held = self.scene(scene_id)
        if object_id not in held.object_ids:
            raise UnknownObjectError(f"Scene {scene_id!r} has no object {object_id!r}. GET /v1/scenes/{scene_id} lists "
                                     "its objects; add new ones with POST /v1/scenes/{scene_id}/objects.",
                                     scene_id, [object_id])
        node = self._node({**obj, "object_id": object_id})
        rows: dict[str, np.ndarray] = {}
        if obj.get("embeddings"):
            dims = {k: int(a.shape[1]) for k, a in held.arrays.items() if not k.startswith("cache.")}
            rows = self._embedding_rows([{**obj, "object_id": object_id}], dims, "object")

        def write(store: Any) -> None:
            scene = self._ensure_stored_cache(store, held)
            name, others = self._cache_plan(scene)
            block = dict(rows)
            if rows:
                block[name] = self._probe_rows([node], rows)
            store.change_objects(scene_id, update=[node], rows=block, drop_arrays=others if rows else [],
                                 caches={name: self._info(name)})

        return self._changed(scene_id, write)

    def remove_objects(self, scene_id: str, object_ids: Sequence[str]) -> dict[str, Any]:
        """``DELETE /v1/scenes/{id}/objects/{object_id}`` / ``POST /v1/scenes/{id}/objects/remove``: remove objects
        (their rows, score rows and edges), one transaction."""
        self._store()
        if len(object_ids) > self.limits.max_objects:
            raise RequestFieldError("object_ids", f"A write holds at most {self.limits.max_objects} objects; got "
                                    f"{len(object_ids)}.")
        self.sync()
        held = self.scene(scene_id)
        unknown = [o for o in dict.fromkeys(object_ids) if o not in set(held.object_ids)]
        if unknown:
            raise UnknownObjectError(f"Scene {scene_id!r} has no object(s) {unknown}; nothing was removed. GET "
                                     f"/v1/scenes/{scene_id} lists its objects.", scene_id, unknown)

        def write(store: Any) -> None:
            scene = self._ensure_stored_cache(store, held)
            name, _ = self._cache_plan(scene)
            store.change_objects(scene_id, remove=list(dict.fromkeys(object_ids)), caches={name: self._info(name)})

        return self._changed(scene_id, write)

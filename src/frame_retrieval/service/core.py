"""The service's engine, without any web framework (numpy only): memory + probes loaded once, answers as JSON.

:class:`FrameService` loads a memory root and a probe set once, brings every scene's eager score cache
``S_s`` ``[n_objects, n_probe_attributes]`` up to date in RAM (the memory on disk is rewritten only with
``write_caches=True``), and answers queries exactly as :func:`frame_retrieval.retrieval.retrieve` does.
The HTTP layer (:mod:`frame_retrieval.service.app`) only maps its methods and errors onto endpoints.

Errors:
    :class:`UnknownSceneError` (HTTP 404): the scene id is not in the memory (close ids are suggested).
    :class:`RequestFieldError` (HTTP 422): a request field has a value that is not allowed; names the field.
    :class:`BackendUnavailableError` (HTTP 503 / 502): the decomposer could not be built or did not answer.
"""

from __future__ import annotations

import difflib
import logging
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from frame_retrieval.memory.model import Scene
from frame_retrieval.queries.base import BACKENDS, Decomposer, Decomposition
from frame_retrieval.retrieval import Answer

logger = logging.getLogger(__name__)

#: Longest short caption returned by ``GET /scenes/{id}/objects`` (longer ones are cut with an ellipsis).
SHORT_CAPTION_MAX = 80


class ServiceError(Exception):
    """Base class of the errors the service reports to clients; ``status`` is the HTTP status code."""

    status = 500

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class UnknownSceneError(ServiceError, KeyError):
    """No scene with this id in the memory (HTTP 404)."""

    status = 404

    def __init__(self, message: str, scene_id: str, close: list[str]) -> None:
        super().__init__(message)
        self.scene_id = scene_id
        self.close = close

    def __str__(self) -> str:  # KeyError would quote the message
        return self.message


class RequestFieldError(ServiceError, ValueError):
    """A request field has a value that is not allowed (HTTP 422); ``field`` names it (e.g. ``"backend"``)."""

    status = 422

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


class BackendUnavailableError(ServiceError, RuntimeError):
    """The decomposer backend is not configured (HTTP 503) or failed to answer (HTTP 502)."""

    def __init__(self, message: str, status: int = 503) -> None:
        super().__init__(message)
        self.status = status


def _short(text: str, limit: int = SHORT_CAPTION_MAX) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1].rstrip() + "…"


class FrameService:
    """A memory and a probe set held in RAM, answering FRAME queries (the engine behind ``frame serve``).

    Args:
        memory_dir: a memory: a folder (``memory.json`` + ``scenes/``), an SQLite file or a ``postgresql://`` URL, see
            :func:`frame_retrieval.memory.db.open_store`.
        probes_dir: a probe directory written by ``frame probes train`` (:meth:`frame_retrieval.probes.ProbeSet.load`).
        decomposer: the default decomposer backend (``"lexicon"``, ``"target"``, ``"llm"`` or ``"oracle"``); a request may name another.
        llm_config: keyword arguments for the ``llm`` backend (``base_url``, ``model``, ``timeout_s``, ``cache_dir``,
            ...); by default it reads ``FRAME_LLM_BASE_URL`` / ``FRAME_LLM_MODEL`` / ``FRAME_LLM_API_KEY``.
        write_caches: save scenes whose score cache was missing or outdated back to the memory (off by default: the
            memory on disk is left untouched and the caches live in RAM only).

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
    ) -> None:
        from frame_retrieval.memory.db import is_memory, memory_location, open_reader
        from frame_retrieval.probes.cache import cache_status, ensure_cache
        from frame_retrieval.probes.model import ProbeSet

        self.default_backend = self._check_backend(decomposer, field="decomposer")
        self.llm_config = dict(llm_config or {})
        self.memory_dir = memory_location(memory_dir)
        self.probes_dir = Path(probes_dir)
        if not is_memory(self.memory_dir):
            raise FileNotFoundError(
                f"{str(self.memory_dir)!r} is not a memory root (no memory.json or memory.db, not an SQLite file). "
                "Point --memory at a folder made by `frame world build` or `frame import ...`, an SQLite memory "
                "(`frame memory import`) or a postgresql:// URL."
            )
        self.store = open_reader(self.memory_dir)
        self.probes = ProbeSet.load(self.probes_dir)
        self.scenes: dict[str, Scene] = {}
        self.cache_origin: dict[str, str] = {}  # scene id -> "disk" (valid stored cache) or "computed"
        to_save: list[Scene] = []
        for scene in self.store.iter_scenes(progress=progress):
            status = cache_status(scene, self.probes)
            try:
                ensure_cache(scene, self.probes)
            except KeyError as e:
                raise ValueError(
                    f"{e.args[0] if e.args else e} The probes in {str(self.probes_dir)!r} (input "
                    f"{self.probes.input_kind!r}) do not fit this memory; use probes trained for it."
                ) from None
            self.scenes[scene.scene_id] = scene
            self.cache_origin[scene.scene_id] = "disk" if status == "valid" else "computed"
            if status != "valid" and write_caches:
                to_save.append(scene)
        if to_save:
            self.store.save_many(to_save, progress=progress)
            logger.info("wrote score caches of %d scene(s) back to %s", len(to_save), self.memory_dir)
        n_computed = sum(1 for v in self.cache_origin.values() if v == "computed")
        logger.info(
            "loaded %d scene(s), %d probes (%s); %d cache(s) computed in RAM",
            len(self.scenes), self.probes.n_attributes, self.probes.hash[:12], n_computed,
        )
        self._decomposers: dict[str, Decomposer] = {}
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _check_backend(name: str, field: str = "backend") -> str:
        if name in BACKENDS:
            return name
        close = difflib.get_close_matches(str(name), BACKENDS, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise RequestFieldError(field, f"Unknown decomposer backend {name!r}.{hint} Allowed: {', '.join(BACKENDS)}.")

    def scene(self, scene_id: str) -> Scene:
        """The loaded scene ``scene_id``; :class:`UnknownSceneError` (with close ids) when absent."""
        scene = self.scenes.get(scene_id)
        if scene is not None:
            return scene
        close = difflib.get_close_matches(str(scene_id), list(self.scenes), n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise UnknownSceneError(
            f"Unknown scene {scene_id!r}.{hint} The memory has {len(self.scenes)} scene(s); GET /scenes lists them.",
            scene_id,
            close,
        )

    def decomposer(self, backend: str | None = None) -> Decomposer:
        """The decomposer of ``backend`` (default: the service's), built once and reused."""
        from frame_retrieval.llm import LLMConfigError
        from frame_retrieval.queries.base import get_decomposer

        name = self._check_backend(backend if backend is not None else self.default_backend)
        with self._lock:
            if name not in self._decomposers:
                config = self.llm_config if name == "llm" else {}
                try:
                    self._decomposers[name] = get_decomposer(name, **config)
                except LLMConfigError as e:
                    raise BackendUnavailableError(f"The llm backend is not available: {e}", status=503) from None
            return self._decomposers[name]

    # ------------------------------------------------------------------ endpoints
    def health(self) -> dict[str, Any]:
        """Liveness and what is loaded: scene/object counts, probe hash and input kind, default backend."""
        from frame_retrieval import __version__

        return {
            "status": "ok",
            "version": __version__,
            "n_scenes": len(self.scenes),
            "n_objects": sum(s.n_objects for s in self.scenes.values()),
            "probes": {
                "hash": self.probes.hash,
                "input_kind": self.probes.input_kind,
                "n_attributes": self.probes.n_attributes,
            },
            "caches": {
                "from_disk": sum(1 for v in self.cache_origin.values() if v == "disk"),
                "computed": sum(1 for v in self.cache_origin.values() if v == "computed"),
            },
            "default_backend": self.default_backend,
            "backends": list(BACKENDS),
        }

    def list_scenes(self) -> dict[str, Any]:
        """``{"scenes": [{"scene_id", "n_objects", "n_rooms"}, ...]}`` in memory order."""
        return {
            "scenes": [
                {"scene_id": sid, "n_objects": s.n_objects, "n_rooms": len(s.rooms)} for sid, s in self.scenes.items()
            ]
        }

    def objects(self, scene_id: str) -> dict[str, Any]:
        """``{"scene_id", "n_objects", "objects": [{"object_id", "row", "category", "short_caption", "room"}]}``."""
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
        """Decompose ``query`` with ``backend`` (default: the service's)."""
        from frame_retrieval.llm import LLMError

        dec = self.decomposer(backend)
        try:
            return dec.decompose(query)
        except LLMError as e:
            raise BackendUnavailableError(f"The llm backend failed to decompose the query: {e}", status=502) from None
        except ValueError as e:  # e.g. the oracle's unknown composition name
            raise RequestFieldError("query", str(e)) from None

    def answer(
        self, scene_id: str, query: str, top_k: int | None = 5, backend: str | None = None
    ) -> tuple[Answer, Decomposition]:
        """Decompose ``query`` and rank ``scene_id``'s objects: the same answer as :func:`frame_retrieval.retrieval.retrieve`.

        The decomposition's note is carried as ``frame query`` does (:func:`~frame_retrieval.retrieval.carry_note`).
        """
        from frame_retrieval.retrieval import carry_note, retrieve

        if top_k is not None and (isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1):
            raise RequestFieldError("top_k", f"top_k must be a positive integer; got {top_k!r}.")
        scene = self.scene(scene_id)
        decomposition = self.decompose(query, backend)
        answer = retrieve(scene, self.probes, decomposition, top_k=top_k)
        return carry_note(answer, decomposition), decomposition

    def query(self, scene_id: str, query: str, top_k: int | None = 5, backend: str | None = None) -> dict[str, Any]:
        """``POST /query``: :meth:`Answer.to_json` plus ``"query"``, ``"top_k"`` and ``"decomposition"``."""
        answer, decomposition = self.answer(scene_id, query, top_k=top_k, backend=backend)
        out = answer.to_json()
        out["query"] = query
        out["top_k"] = top_k
        out["decomposition"] = decomposition.to_json()
        return out

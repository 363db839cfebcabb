"""The FRAME HTTP service (FastAPI + uvicorn, optional: ``pip install 'frame-retrieval[service]'``).

Python::

    from frame_retrieval.service import create_app
    app = create_app("world/", "probes/")            # a FastAPI app; run it with any ASGI server

    from frame_retrieval.service import FrameService  # the same engine without HTTP (numpy only)
    FrameService("world/", "probes/").query("house_000", "a wooden table", top_k=3)

Shell: ``frame serve --memory world/ --probes probes/`` (binds to 127.0.0.1:8000; any other address needs
``--token``). Endpoints (versioned under ``/v1``), the web page (``/ui``) and the limits: docs/service.md.
Importing this package needs neither fastapi nor uvicorn; :func:`create_app` and :func:`serve` import them and
fail with the install hint when they are missing.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from frame_retrieval._deps import install_hint, require
from frame_retrieval.service.core import (
    BackendUnavailableError,
    ConflictError,
    FrameService,
    RateLimitedError,
    RequestFieldError,
    ServiceError,
    ServiceLimits,
    UnknownObjectError,
    UnknownSceneError,
)
from frame_retrieval.service.server import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    TOKEN_ENV,
    TokenRequiredError,
    check_exposure,
    exposure_warning,
    is_loopback,
)

if TYPE_CHECKING:
    from fastapi import FastAPI

    from frame_retrieval.limits import InputLimits

INSTALL_HINT = install_hint("service")


def require_service_dependencies() -> None:
    """Raise :class:`frame_retrieval._deps.MissingDependencyError` (an ImportError with the install hint) when
    fastapi, pydantic or uvicorn is missing."""
    for module in ("fastapi", "pydantic", "uvicorn"):
        require(module, "service", "the FRAME HTTP service")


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
    """Load the memory and probes once and return the FastAPI app (see :mod:`frame_retrieval.service.app`).

    Args:
        memory_dir: a memory root; every scene is loaded and its eager score cache ensured in RAM.
        probes_dir: a probe directory.
        decomposer: default backend for requests that name none: ``"lexicon"`` | ``"target"`` | ``"llm"`` | ``"oracle"``.
        llm_config: keyword arguments for the llm backend (``base_url``, ``model``, ``timeout_s``, ``cache_dir``).
        write_caches: also save the scenes whose cache had to be computed back to the memory (default: RAM only).
        limits: request body size and JSON depth limits (default :meth:`InputLimits.from_env`, i.e. the
            ``FRAME_MAX_BODY_BYTES`` / ``FRAME_MAX_JSON_DEPTH`` variables); kept in ``app.state.input_limits``.
        token: the bearer token every API request must carry (None: none); kept in ``app.state.token``.
        service_limits: batch size, objects per write, write body size, LLM rate per client and cache cap.
        refresh_s: at most this often the memory's version is read to notice other processes' changes (0: always).

    Raises:
        ImportError: fastapi/pydantic/uvicorn missing (with the install hint).
        FileNotFoundError, ValueError: the memory or probes cannot be read or do not fit together.
    """
    require_service_dependencies()
    from frame_retrieval.service.app import create_app as _create_app

    return _create_app(memory_dir, probes_dir, decomposer, llm_config=llm_config, write_caches=write_caches,
                       limits=limits, token=token, service_limits=service_limits, refresh_s=refresh_s)


def serve(
    memory_dir: str | os.PathLike[str],
    probes_dir: str | os.PathLike[str],
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    decomposer: str = "lexicon",
    *,
    llm_config: Mapping[str, Any] | None = None,
    write_caches: bool = False,
    log_level: str = "info",
    token: str | None = None,
    workers: int = 1,
) -> None:
    """Serve the HTTP API with uvicorn until interrupted (see :func:`frame_retrieval.service.server.serve`)."""
    require_service_dependencies()
    from frame_retrieval.service.server import serve as _serve

    _serve(
        memory_dir, probes_dir, host, port, decomposer,
        llm_config=llm_config, write_caches=write_caches, log_level=log_level, token=token, workers=workers,
    )


__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "INSTALL_HINT",
    "TOKEN_ENV",
    "BackendUnavailableError",
    "ConflictError",
    "FrameService",
    "RateLimitedError",
    "RequestFieldError",
    "ServiceError",
    "ServiceLimits",
    "TokenRequiredError",
    "UnknownObjectError",
    "UnknownSceneError",
    "check_exposure",
    "create_app",
    "exposure_warning",
    "is_loopback",
    "require_service_dependencies",
    "serve",
]

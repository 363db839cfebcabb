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
    from frame_retrieval.service.app import create_app
    from frame_retrieval.service.server import serve

INSTALL_HINT = install_hint("service")


def require_service_dependencies() -> None:
    """Raise :class:`frame_retrieval._deps.MissingDependencyError` (an ImportError with the install hint) when
    fastapi, pydantic or uvicorn is missing."""
    for module in ("fastapi", "pydantic", "uvicorn"):
        require(module, "service", "the FRAME HTTP service")


def __getattr__(name: str) -> Any:
    """:func:`create_app` (:func:`frame_retrieval.service.app.create_app`) and :func:`serve`
    (:func:`frame_retrieval.service.server.serve`), imported on first use: they need fastapi, pydantic and uvicorn,
    and fail with the install hint (:func:`require_service_dependencies`) when those are missing."""
    if name in ("create_app", "serve"):
        require_service_dependencies()
        from frame_retrieval.service import app, server

        return app.create_app if name == "create_app" else server.serve
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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

"""Running the service with uvicorn (``frame serve``): loopback by default; a token required for any other address.

One process (``workers=1``) serves the app built here; several workers (``workers=N``) are N processes started by
uvicorn, each opening the memory itself (:func:`worker_app` reads the settings from ``FRAME_SERVE_SETTINGS``). On a
database memory they share it safely: each write is one transaction and each worker follows the memory's version
counter (``refresh_s``).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import uvicorn
    from fastapi import FastAPI

logger = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")
#: The environment variable holding the bearer token when ``--token`` is not given.
TOKEN_ENV = "FRAME_SERVICE_TOKEN"
#: The environment variable through which :func:`serve` hands its settings to worker processes.
SETTINGS_ENV = "FRAME_SERVE_SETTINGS"


def is_loopback(host: str) -> bool:
    """True when ``host`` only accepts connections from this machine (``127.0.0.0/8``, ``::1``, ``localhost``)."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class TokenRequiredError(ValueError):
    """A non-loopback bind without a token."""


def check_exposure(host: str, token: str | None) -> None:
    """Refuse a non-loopback ``host`` without a token (:class:`TokenRequiredError`, saying how to set one)."""
    if is_loopback(host) or token:
        return
    what = "every network interface" if host in ("0.0.0.0", "::", "[::]") else f"{host!r}"
    raise TokenRequiredError(
        f"Listening on {what} needs a token, so that only clients that know it can read or change the memory: "
        f"pass --token TOKEN (or set {TOKEN_ENV}), e.g. --token \"$(python -c 'import secrets; "
        f"print(secrets.token_urlsafe(32))')\", and send 'Authorization: Bearer TOKEN'. Or bind to {DEFAULT_HOST}."
    )


def exposure_warning(host: str, token: str | None = None) -> str | None:
    """The warning to show when ``host`` is not a loopback address, else None."""
    if is_loopback(host):
        return None
    what = "every network interface" if host in ("0.0.0.0", "::", "[::]") else f"{host!r}"
    extra = "every request needs the token" if token else "the service has no token"
    return (
        f"the FRAME service will listen on {what}: anyone who can reach this machine can connect ({extra}; the "
        "traffic is plain HTTP, so put TLS in front, e.g. a reverse proxy or an SSH tunnel)."
    )


def server_config(
    app: FastAPI | str, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, log_level: str = "info",
    workers: int = 1,
) -> uvicorn.Config:
    """The uvicorn configuration for ``app`` (validated; nothing is bound yet)."""
    import uvicorn

    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"port must be an integer in 1..65535; got {port!r}.")
    if not host or not host.strip():
        raise ValueError(f"host must be an address or name to bind to (default {DEFAULT_HOST}); got {host!r}.")
    if log_level not in LOG_LEVELS:
        raise ValueError(f"log_level must be one of {', '.join(LOG_LEVELS)}; got {log_level!r}.")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer; got {workers!r}.")
    factory = isinstance(app, str)
    return uvicorn.Config(app, host=host, port=port, log_level=log_level, workers=workers, factory=factory,
                          access_log=False, server_header=False)


def app_from_settings(settings: Mapping[str, Any]) -> FastAPI:
    """Build the app from :func:`serve`'s JSON-ready settings (what each worker process does)."""
    from frame_retrieval.limits import InputLimits
    from frame_retrieval.service.app import create_app
    from frame_retrieval.service.core import ServiceLimits

    return create_app(
        settings["memory"], settings["probes"], settings.get("backend", "lexicon"),
        llm_config=settings.get("llm_config"), write_caches=bool(settings.get("write_caches", False)),
        limits=InputLimits(**settings["input_limits"]) if settings.get("input_limits") else None,
        token=settings.get("token"),
        service_limits=ServiceLimits(**settings["service_limits"]) if settings.get("service_limits") else None,
        refresh_s=float(settings.get("refresh_s", 0.0)),
    )


def worker_app() -> FastAPI:
    """The app of one worker process (uvicorn ``factory``): settings from ``FRAME_SERVE_SETTINGS``."""
    from frame_retrieval._wording import cli_wording

    with cli_wording(False):
        return app_from_settings(json.loads(os.environ[SETTINGS_ENV]))


def serve_settings(settings: Mapping[str, Any], host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                   log_level: str = "info", workers: int = 1, app: FastAPI | None = None) -> None:
    """Serve until interrupted (blocking): one process with ``app`` (built from ``settings`` when None), or
    ``workers`` processes that each build it from ``settings``."""
    import uvicorn

    check_exposure(host, settings.get("token"))
    if workers > 1:
        os.environ[SETTINGS_ENV] = json.dumps(dict(settings))
        server_config("frame_retrieval.service.server:worker_app", host=host, port=port, log_level=log_level,
                      workers=workers)  # validates
        uvicorn.run("frame_retrieval.service.server:worker_app", factory=True, host=host, port=port,
                    log_level=log_level, workers=workers, access_log=False, server_header=False)
        return
    uvicorn.Server(server_config(app or app_from_settings(settings), host=host, port=port,
                                 log_level=log_level)).run()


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
    """Open the memory and probes, then serve the HTTP API with uvicorn until interrupted (blocking).

    Binds to ``127.0.0.1`` unless ``host`` says otherwise; any other address needs a ``token``
    (:class:`TokenRequiredError` without one).
    """
    settings: dict[str, Any] = {"memory": str(memory_dir), "probes": str(probes_dir), "backend": decomposer,
                "llm_config": dict(llm_config or {}), "write_caches": write_caches,
                "token": token or os.environ.get(TOKEN_ENV) or None}
    warning = exposure_warning(host, settings["token"])
    if warning:
        logger.warning(warning)
    serve_settings(settings, host=host, port=port, log_level=log_level, workers=workers)


def run_app(app: FastAPI, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, log_level: str = "info") -> None:
    """Serve an already built app with uvicorn until interrupted (blocking); a non-loopback ``host`` needs the
    app to have a token (``app.state.token``)."""
    import uvicorn

    check_exposure(host, getattr(app.state, "token", None))
    uvicorn.Server(server_config(app, host=host, port=port, log_level=log_level)).run()

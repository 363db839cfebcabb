"""Running the service with uvicorn (``frame serve``): loopback by default, a warning for any other address."""

from __future__ import annotations

import ipaddress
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


def is_loopback(host: str) -> bool:
    """True when ``host`` only accepts connections from this machine (``127.0.0.0/8``, ``::1``, ``localhost``)."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str) -> str | None:
    """The warning to show when ``host`` is not a loopback address, else None."""
    if is_loopback(host):
        return None
    what = "every network interface" if host in ("0.0.0.0", "::", "[::]") else f"{host!r}"
    return (
        f"the FRAME service will listen on {what}: anyone who can reach this machine can query the memory, and "
        f"the service has no authentication. Use --host {DEFAULT_HOST} (the default) unless you mean it."
    )


def server_config(
    app: FastAPI, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, log_level: str = "info"
) -> uvicorn.Config:
    """The uvicorn configuration for ``app`` (validated; nothing is bound yet)."""
    import uvicorn

    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"port must be an integer in 1..65535; got {port!r}.")
    if not host or not host.strip():
        raise ValueError(f"host must be an address or name to bind to (default {DEFAULT_HOST}); got {host!r}.")
    if log_level not in LOG_LEVELS:
        raise ValueError(f"log_level must be one of {', '.join(LOG_LEVELS)}; got {log_level!r}.")
    return uvicorn.Config(app, host=host, port=port, log_level=log_level)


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
) -> None:
    """Load the memory and probes, then serve the HTTP API with uvicorn until interrupted (blocking).

    Binds to ``127.0.0.1`` unless ``host`` says otherwise; any non-loopback address is logged as a warning.
    """
    from frame_retrieval.service.app import create_app

    warning = exposure_warning(host)
    if warning:
        logger.warning(warning)
    app = create_app(memory_dir, probes_dir, decomposer, llm_config=llm_config, write_caches=write_caches)
    run_app(app, host=host, port=port, log_level=log_level)


def run_app(app: FastAPI, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, log_level: str = "info") -> None:
    """Serve an already built app with uvicorn until interrupted (blocking)."""
    import uvicorn

    uvicorn.Server(server_config(app, host=host, port=port, log_level=log_level)).run()

"""`frame serve` command: the HTTP API over a memory and a probe set (FastAPI + uvicorn)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from frame_retrieval._deps import MissingDependencyError
from frame_retrieval.cli._checks import check_host, limits_from_options, os_error_message
from frame_retrieval.cli.common import fail

if TYPE_CHECKING:  # the service (fastapi) is imported when the command runs, so that --help needs no import
    from fastapi import FastAPI

    from frame_retrieval.limits import InputLimits
    from frame_retrieval.service.core import ServiceLimits

DEFAULT_HOST = "127.0.0.1"  # same as frame_retrieval.service.server.DEFAULT_HOST (kept here so --help needs no import)
DEFAULT_PORT = 8000


def serve(
    memory: str = typer.Option(
        ..., "--memory", help="Memory: a folder (memory.json + scenes/), an SQLite file or a postgresql:// URL."
    ),
    probes: Path = typer.Option(..., "--probes", help="Probe directory (from `frame probes train`)."),
    host: str = typer.Option(
        DEFAULT_HOST,
        "--host",
        help="Address to bind. Default: this machine only; 0.0.0.0 exposes it to the network (needs --token).",
    ),
    port: int = typer.Option(DEFAULT_PORT, "--port", help="TCP port."),
    backend: str = typer.Option("lexicon", "--backend", help="Default decomposer: lexicon | target | llm | oracle."),
    write_caches: bool = typer.Option(
        False, "--write-caches", help="Save score caches computed at startup back into the memory (default: RAM only)."
    ),
    log_level: str = typer.Option("info", "--log-level", help="uvicorn log level: critical|error|warning|info|debug."),
    llm_base_url: str | None = typer.Option(
        None, "--llm-base-url", help="OpenAI-compatible base URL (else FRAME_LLM_BASE_URL)."
    ),
    llm_model: str | None = typer.Option(
        None, "--llm-model", help="Model name (else FRAME_LLM_MODEL, default gpt-4o-mini)."
    ),
    llm_timeout: float = typer.Option(60.0, "--llm-timeout", help="Seconds per LLM request attempt."),
    max_body_bytes: int | None = typer.Option(
        None, "--max-body-bytes", help="Largest request body in bytes (else FRAME_MAX_BODY_BYTES, 65536); larger: 413."
    ),
    max_json_depth: int | None = typer.Option(
        None, "--max-json-depth", help="Deepest JSON nesting of a request body (else FRAME_MAX_JSON_DEPTH, 64)."
    ),
    token: str | None = typer.Option(
        None,
        "--token",
        envvar="FRAME_SERVICE_TOKEN",
        show_envvar=True,
        help="Bearer token every API request must carry (else FRAME_SERVICE_TOKEN); required off loopback.",
    ),
    workers: int = typer.Option(1, "--workers", help="Server processes (each holds the memory; database: shared)."),
    refresh_s: float = typer.Option(
        0.0,
        "--refresh-s",
        help="Read the memory's version at most this often to see other processes' writes (0: always).",
    ),
    max_batch: int = typer.Option(64, "--max-batch", help="Queries in one POST /v1/query/batch."),
    max_objects: int = typer.Option(5000, "--max-objects", help="Objects in one write request."),
    max_write_body_bytes: int = typer.Option(
        64 * 1024 * 1024, "--max-write-body-bytes", help="Body bytes of a write (objects carry embeddings)."
    ),
    llm_per_minute: float = typer.Option(30.0, "--llm-per-minute", help="LLM-backed requests per client and minute."),
    llm_burst: int = typer.Option(5, "--llm-burst", help="LLM-backed requests a client may send at once."),
    llm_cache_entries: int = typer.Option(
        10_000, "--llm-cache-entries", help="Most new LLM answers stored in the on-disk cache (0: none)."
    ),
) -> None:
    """Serve FRAME over HTTP: /v1 queries, search, batches, scene and object writes; the web page at /ui, docs at /docs."""
    _import_service()
    _check_address(host, port)
    limits = limits_from_options(max_body_bytes=max_body_bytes, max_json_depth=max_json_depth)
    _check_run_options(log_level, workers, refresh_s)
    token = token.strip() if token else None
    service_limits = _service_limits(
        host,
        token,
        max_batch=max_batch,
        max_objects=max_objects,
        max_write_body_bytes=max_write_body_bytes,
        llm_per_minute=llm_per_minute,
        llm_burst=llm_burst,
        llm_cache_entries=llm_cache_entries,
    )
    _warn_exposure(host, token)
    llm_config: dict[str, Any] = {"base_url": llm_base_url, "model": llm_model, "timeout_s": llm_timeout}
    app, settings = _open_app(
        memory, probes, backend, llm_config, write_caches, token, refresh_s, limits, service_limits
    )
    _print_banner(app, host, port, backend=backend, token=token, workers=workers)
    _run(app, settings, host=host, port=port, log_level=log_level, workers=workers)


def _import_service() -> None:
    """Import the service (fastapi, pydantic, uvicorn) before any option is checked: a missing dependency raises the
    install hint, any other import error ends the command."""
    try:
        from frame_retrieval.service import ServiceLimits, check_exposure, create_app, exposure_warning  # noqa: F401
        from frame_retrieval.service.server import LOG_LEVELS, TokenRequiredError, serve_settings  # noqa: F401
    except MissingDependencyError:
        raise  # one install hint, exit code 1 (cli.main.FrameGroup)
    except ImportError as e:
        fail(str(e))


def _check_address(host: str, port: int) -> None:
    """End the command when ``port`` is not a TCP port or ``host`` cannot be bound to."""
    if not 1 <= port <= 65535:
        fail(f"--port must be in 1..65535; got {port}.")
    check_host(host)


def _check_run_options(log_level: str, workers: int, refresh_s: float) -> None:
    """End the command on an unknown ``--log-level``, fewer than one worker or a negative ``--refresh-s``."""
    from frame_retrieval.service.server import LOG_LEVELS

    if log_level not in LOG_LEVELS:
        fail(f"--log-level must be one of {', '.join(LOG_LEVELS)}; got {log_level!r}.")
    if workers < 1:
        fail(f"--workers must be a positive integer; got {workers}.")
    if refresh_s < 0:
        fail(f"--refresh-s must be >= 0 seconds; got {refresh_s:g}.")


def _service_limits(host: str, token: str | None, **fields: Any) -> ServiceLimits:
    """Refuse a non-loopback ``host`` without a token, and return ``ServiceLimits(**fields)``; either error ends the
    command (a bad limit named by its option)."""
    from frame_retrieval.service import ServiceLimits, check_exposure
    from frame_retrieval.service.server import TokenRequiredError

    try:
        check_exposure(host, token)
        return ServiceLimits(**fields)
    except (TokenRequiredError, ValueError) as e:
        fail(
            str(e).replace("ServiceLimits.", "--").replace("_", "-")
            if not isinstance(e, TokenRequiredError)
            else str(e)
        )


def _warn_exposure(host: str, token: str | None) -> None:
    """Print a warning to stderr when ``host`` is reachable from other machines."""
    from frame_retrieval.service import exposure_warning

    warning = exposure_warning(host, token)
    if warning:
        typer.echo(f"Warning: {warning}", err=True)


def _open_app(
    memory: str,
    probes: Path,
    backend: str,
    llm_config: dict[str, Any],
    write_caches: bool,
    token: str | None,
    refresh_s: float,
    limits: InputLimits,
    service_limits: ServiceLimits,
) -> tuple[FastAPI, dict[str, Any]]:
    """Open the memory and probes and return the app (:func:`create_app`) and the JSON-ready settings from which
    each worker process builds it; a bad memory, probe set or backend ends the command, a missing dependency raises
    the install hint."""
    from dataclasses import asdict

    from frame_retrieval.service import create_app

    try:
        app = create_app(
            memory,
            probes,
            backend,
            llm_config=llm_config,
            write_caches=write_caches,
            limits=limits,
            token=token,
            service_limits=service_limits,
            refresh_s=refresh_s,
        )
    except MissingDependencyError:
        raise  # one install hint, exit code 1 (cli.main.FrameGroup)
    except (ValueError, FileNotFoundError, KeyError, ImportError) as e:
        fail(str(e.args[0]) if e.args else str(e))
    settings = {
        "memory": str(memory),
        "probes": str(probes),
        "backend": backend,
        "llm_config": llm_config,
        "write_caches": write_caches,
        "token": token,
        "refresh_s": refresh_s,
        "input_limits": asdict(limits),
        "service_limits": asdict(service_limits),
    }
    return app, settings


def _shown_host(host: str) -> str:
    """``host`` as it stands in a URL (an IPv6 address in brackets)."""
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def _print_banner(app: FastAPI, host: str, port: int, *, backend: str, token: str | None, workers: int) -> None:
    """Print to stderr what is served (scenes, objects, probes, backend, writability, token, workers) and where."""
    health = app.state.service.health()
    typer.echo(
        f"FRAME service: {health['n_scenes']} scene(s), {health['n_objects']} object(s), "
        f"{health['probes']['n_attributes']} probes ({health['probes']['input_kind']}), backend {backend}"
        f"{', writable' if health['store']['writable'] else ', read-only (a folder)'}"
        f"{', token required' if token else ''}, {workers} worker(s); "
        f"http://{_shown_host(host)}:{port}  (web page at /ui, API docs at /docs)",
        err=True,
    )


def _run(app: FastAPI, settings: dict[str, Any], *, host: str, port: int, log_level: str, workers: int) -> None:
    """Serve until interrupted: ``app`` in this process (one worker) or ``workers`` processes built from
    ``settings``; a bad setting or an address that cannot be bound ends the command."""
    from frame_retrieval._wording import cli_wording
    from frame_retrieval.service.server import serve_settings

    try:
        with cli_wording(False):  # answers to HTTP clients name no CLI flags
            serve_settings(
                settings, host=host, port=port, log_level=log_level, workers=workers, app=app if workers == 1 else None
            )
    except ValueError as e:
        fail(str(e))
    except OSError as e:  # e.g. the address is in use or not on this machine
        fail(f"cannot listen on {_shown_host(host)}:{port}: {os_error_message(e)}. Choose another --port or --host.")


def register(app: typer.Typer) -> None:
    """Add the top-level `serve` command to the app."""
    app.command("serve")(serve)

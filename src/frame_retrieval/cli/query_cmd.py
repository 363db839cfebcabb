"""`frame query` command."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli.common import fail, print_json


def query(
    text: str = typer.Argument(..., help="The query (with --backend oracle: a composition name)."),
    memory: str = typer.Option(..., "--memory", help="Memory: a folder, an SQLite file or a postgresql:// URL."),
    probes: Path | None = typer.Option(
        None, "--probes", help="Probe directory (default: the caption probes shipped with the package, for a memory "
        "whose captions were encoded by the bundled MiniLM; docs/probes.md)."
    ),
    scene: str = typer.Option(..., "--scene", help="Scene id."),
    top: int = typer.Option(5, "--top", help="How many objects to print."),
    as_json: bool = typer.Option(False, "--json", help="Print the answer as one JSON object."),
    backend: str = typer.Option("lexicon", "--backend", help="Decomposer: lexicon | target | llm | oracle."),
    lazy: bool = typer.Option(False, "--lazy", help="Evaluate only the probes the query needs (no score cache)."),
    llm_base_url: str | None = typer.Option(None, "--llm-base-url", help="With --backend llm: OpenAI-compatible base URL (else FRAME_LLM_BASE_URL)."),
    llm_model: str | None = typer.Option(None, "--llm-model", help="With --backend llm: model name (else FRAME_LLM_MODEL, default gpt-4o-mini)."),
    llm_timeout: float = typer.Option(60.0, "--llm-timeout", help="With --backend llm: seconds per request attempt."),
    llm_cache_dir: Path | None = typer.Option(None, "--llm-cache-dir", help="LLM answer cache (else FRAME_LLM_CACHE_DIR or ~/.cache)."),
    no_llm_cache: bool = typer.Option(False, "--no-llm-cache", help="Do not read or write the LLM answer cache."),
) -> None:
    """Rank a scene's objects for a query: rank, id, category, short caption, room, score, evidence (--json: all)."""
    from frame_retrieval.llm import LLMError
    from frame_retrieval.retrieval import describe_object, format_answer, query_memory

    if top < 1:
        fail(f"--top must be a positive integer; got {top}.")
    config: dict[str, Any] = {}
    if backend == "llm":
        config = {"base_url": llm_base_url, "model": llm_model, "timeout_s": llm_timeout,
                  "cache_dir": False if no_llm_cache else llm_cache_dir}
    try:
        answer, decomposition, found = query_memory(memory, probes, scene, text, top_k=top, backend=backend,
                                                    lazy=lazy, decomposer_config=config)
    except (ValueError, FileNotFoundError, KeyError, ImportError, LLMError) as e:
        fail(str(e.args[0]) if e.args else str(e))
    used = _probes_used(probes)
    if as_json:
        out = answer.to_json()
        for obj in out["ranked"]:
            obj.update(describe_object(found, obj["row"]))
        out["query"] = text
        out["decomposition"] = decomposition
        out["answered_by"] = used
        print_json(out)
    else:
        if used["source"] != "given":
            typer.echo(f"Method: {used['description']} (no --probes given).")
        typer.echo(format_answer(answer, found))


def _probes_used(probes: Path | None) -> dict[str, Any]:
    """What answered: ``{"source": "given", "path"}``, or without ``--probes`` the measured default:
    ``{"source": "shipped", "hash", "attributes", "description"}`` or ``{"source": "zero-shot", "description"}``."""
    if probes is not None:
        return {"source": "given", "path": str(probes)}
    from frame_retrieval.probes.shipped import DEFAULT_WITHOUT_PROBES, describe, shipped_probes

    if DEFAULT_WITHOUT_PROBES == "zero-shot":
        return {"source": "zero-shot", "method": "zs-caption",
                "description": "zero-shot caption similarity (cosine between the query's and each caption's "
                "embedding)"}
    ps = shipped_probes()
    return {"source": "shipped", "hash": ps.hash, "attributes": ps.n_attributes,
            "description": describe(ps)}


def register(app: typer.Typer) -> None:
    """Add the `query` command to the top-level app."""
    app.command("query")(query)

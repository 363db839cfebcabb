"""`frame query` command."""

from __future__ import annotations

from pathlib import Path

import typer

from frame_retrieval.cli.common import fail, print_json


def query(
    text: str = typer.Argument(..., help="The query (with --backend oracle: a composition name)."),
    memory: Path = typer.Option(..., "--memory", help="Memory root."),
    probes: Path = typer.Option(..., "--probes", help="Probe directory."),
    scene: str = typer.Option(..., "--scene", help="Scene id."),
    top: int = typer.Option(5, "--top", help="How many objects to print."),
    as_json: bool = typer.Option(False, "--json", help="Print the answer as one JSON object."),
    backend: str = typer.Option("lexicon", "--backend", help="Decomposer: lexicon | llm | oracle."),
    lazy: bool = typer.Option(False, "--lazy", help="Evaluate only the probes the query needs (no score cache)."),
) -> None:
    """Rank a scene's objects for a query and show the per-attribute evidence."""
    from frame_retrieval.retrieval import format_answer, query_memory

    if top < 1:
        fail(f"--top must be a positive integer; got {top}.")
    try:
        answer, decomposition = query_memory(memory, probes, scene, text, top_k=top, backend=backend, lazy=lazy)
    except (ValueError, FileNotFoundError, KeyError, ImportError) as e:
        fail(str(e.args[0]) if e.args else str(e))
    if as_json:
        out = answer.to_json()
        out["query"] = text
        out["decomposition"] = decomposition
        print_json(out)
    else:
        typer.echo(format_answer(answer))


def register(app: typer.Typer) -> None:
    """Add the `query` command to the top-level app."""
    app.command("query")(query)

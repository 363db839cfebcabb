"""`frame search` command: one query ranked over every scene of a memory."""

from __future__ import annotations

from pathlib import Path

import typer

from frame_retrieval.cli.common import fail, print_json


def search(
    text: str = typer.Argument(..., help="The query (with --backend oracle: a composition name)."),
    memory: str = typer.Option(..., "--memory", help="Memory: a folder, an SQLite file or a postgresql:// URL."),
    probes: Path = typer.Option(..., "--probes", help="Probe directory."),
    top: int = typer.Option(5, "--top", help="How many objects to print (over all scenes)."),
    scenes: str | None = typer.Option(None, "--scenes", help="Only these scenes, ids separated by commas."),
    as_json: bool = typer.Option(False, "--json", help="Print the answer as one JSON object."),
    backend: str = typer.Option("lexicon", "--backend", help="Decomposer: lexicon | oracle (| llm, from the env)."),
) -> None:
    """Rank the objects of every scene of a memory for a query: rank, scene, object, score, evidence (--json: all)."""
    from frame_retrieval.llm import LLMError
    from frame_retrieval.search import search_memory

    if top < 1:
        fail(f"--top must be a positive integer; got {top}.")
    ids = None if scenes is None else [s.strip() for s in scenes.split(",") if s.strip()]
    try:
        answer, decomposition = search_memory(memory, probes, text, top_k=top, scene_ids=ids, backend=backend)
    except (ValueError, FileNotFoundError, KeyError, ImportError, LLMError) as e:
        fail(str(e.args[0]) if e.args else str(e))
    if as_json:
        out = answer.to_json()
        out["query"] = text
        out["decomposition"] = decomposition
        print_json(out)
        return
    terms = [f"{a}={w:g}" for a, w in answer.weights.items()] + [f"not {a}={w:g}" for a, w in answer.exclusions.items()]
    if terms:
        typer.echo("weights: " + ", ".join(terms))
    if answer.note:
        typer.echo(f"note: {answer.note}")
    typer.echo(f"searched {answer.n_objects} objects in {answer.n_scenes} scene(s)"
               + (f"; {len(answer.computed)} scored in RAM (no valid stored cache: `frame probes cache` stores one)"
                  if answer.computed else ""))
    for k, h in enumerate(answer.hits, 1):
        ev = "  ".join(f"{a}={s:.3f}" for a, s in h.evidence.items())
        typer.echo(f"{k:>3}. {h.scene_id:<16} {h.object_id:<20} {h.score:.4f}   {ev}")


def register(app: typer.Typer) -> None:
    """Add the `search` command to the top-level app."""
    app.command("search")(search)

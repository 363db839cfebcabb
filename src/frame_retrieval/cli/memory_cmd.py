"""`frame memory ...` commands: list a memory root's scenes, rebuild its index."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=True)


@app.command("scenes")
def scenes(
    memory: Path = typer.Option(..., "--memory", help="A memory root (memory.json + scenes/)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """List the scenes of a memory root (id and object count, in index order), e.g. for `frame query --scene`."""
    from frame_retrieval.memory.store import MemoryStore

    try:
        store = MemoryStore(memory)
    except (ValueError, OSError) as e:
        fail(str(e))
    rows: list[dict[str, Any]] = [{"scene_id": sid, "n_objects": store.n_objects(sid)} for sid in store.scene_ids()]
    if as_json:
        print_json({"memory": str(memory), "meta": store.meta, "scenes": rows})
        return
    typer.echo(f"{memory}: {len(rows)} scene(s), {sum(r['n_objects'] for r in rows)} objects")
    for r in rows:
        typer.echo(f"  {r['scene_id']}  ({r['n_objects']} objects)")


@app.command("reindex")
def reindex(
    memory: Path = typer.Option(..., "--memory", help="A memory root whose index (memory.json) to rebuild."),
) -> None:
    """Rebuild memory.json from the scene files under scenes/ (each is validated), also when memory.json itself is
    damaged: after an interrupted save, an edit by hand, or copying scene files in."""
    from frame_retrieval.memory.store import MemoryStore

    try:
        store = MemoryStore.rebuild_index(memory, progress=progress_enabled())
    except (ValueError, OSError) as e:
        fail(str(e))
    typer.echo(f"Rebuilt the index of {memory}: {len(store)} scene(s).")

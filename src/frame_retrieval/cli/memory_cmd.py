"""`frame memory ...` commands: list a memory root's scenes, rebuild its index; info, check, vacuum, export and
import for database memories (SQLite, PostgreSQL; :mod:`frame_retrieval.memory.db`)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=True)


@app.command("scenes")
def scenes(
    memory: str = typer.Option(
        ..., "--memory", help="A memory: a folder (memory.json + scenes/), an SQLite file or a postgresql:// URL."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """List the scenes of a memory (id and object count, in order), e.g. for `frame query --scene`."""
    from frame_retrieval.memory.db import open_reader

    try:
        store = open_reader(memory)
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


# ------------------------------------------------------------------------------------------------ database memories
_LOCATION_HELP = (
    "A memory: an SQLite file (e.g. memory.db), a folder holding memory.db or memory.json, or a "
    "postgresql://USER@HOST:PORT/DBNAME[?schema=NAME] URL."
)


def _open(location: str) -> Any:
    from frame_retrieval.memory.db import open_store

    try:
        return open_store(location)
    except (ValueError, OSError) as e:
        fail(str(e))


@contextmanager
def _opened(location: str) -> Iterator[Any]:
    """The store at ``location``, closed afterwards; a ValueError/OSError while using it is one clean CLI error."""
    store = _open(location)
    try:
        yield store
    except (ValueError, OSError) as e:
        fail(str(e))
    finally:
        store.close()


@app.command("info")
def info(
    memory: str = typer.Argument(..., help=_LOCATION_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (engine, n_scenes, n_objects, scenes)."),
) -> None:
    """Show a memory: its engine (sqlite, postgresql or folder), scene and object counts, and each scene."""
    from frame_retrieval.memory.db import describe_store

    with _opened(memory) as store:
        doc = describe_store(store)
    if as_json:
        print_json(doc)
        return
    extra = f", schema {doc['schema_version']}, version {doc['version']}" if "schema_version" in doc else ""
    typer.echo(f"{doc['location']} ({doc['engine']}{extra}): {doc['n_scenes']} scene(s), {doc['n_objects']} objects")
    for r in doc["scenes"]:
        typer.echo(f"  {r['scene_id']}  ({r['n_objects']} objects)")


@app.command("check")
def check(memory: str = typer.Argument(..., help=_LOCATION_HELP)) -> None:
    """Check a memory's integrity (engine check, orphaned rows, every scene loaded and its digests recomputed).
    Exit 0 when intact; exit 1 with each problem named otherwise."""
    from frame_retrieval.memory.db import check_store

    with _opened(memory) as store:
        problems = check_store(store)
        n = len(store)
    if problems:
        for p in problems:
            typer.echo(f"problem: {p}", err=True)
        fail(
            f"{memory}: {len(problems)} problem(s) found. Restore the memory from an export (`frame memory import`), "
            "or re-save the scenes named above.",
            code=1,
        )
    typer.echo(f"{memory}: intact ({n} scene(s) checked).")


@app.command("vacuum")
def vacuum(memory: str = typer.Argument(..., help="A database memory (SQLite file or postgresql:// URL).")) -> None:
    """Give a database memory's free space back and refresh its statistics (SQLite VACUUM, PostgreSQL VACUUM ANALYZE)."""
    from frame_retrieval.memory.db import DbStore

    store = _open(memory)
    if not isinstance(store, DbStore):
        fail(f"{memory} is a JSON + safetensors folder, which has nothing to vacuum; vacuum applies to database "
             "memories (an SQLite file or a postgresql:// URL).")
    try:
        store.vacuum()
    except (ValueError, OSError) as e:
        fail(str(e))
    finally:
        store.close()
    typer.echo(f"Vacuumed {store.location}.")


@app.command("export")
def export(
    memory: str = typer.Argument(..., help=_LOCATION_HELP),
    out: Path = typer.Argument(..., help="A new (or empty) folder for the JSON + safetensors export."),
) -> None:
    """Export a memory as a JSON + safetensors folder (memory.json + scenes/), the portable, diffable format that
    every FRAME command reads. The folder appears complete or not at all."""
    from frame_retrieval.memory.db import export_folder

    with _opened(memory) as store:
        export_folder(store, out, progress=progress_enabled())
        n = len(store)
    typer.echo(f"Exported {n} scene(s) to {out}.")


@app.command("import")
def import_(
    folder: Path = typer.Argument(..., help="A JSON + safetensors memory folder (memory.json + scenes/)."),
    dest: str = typer.Argument(..., help="The database memory to write: an SQLite path or a postgresql:// URL."),
    append: bool = typer.Option(False, "--append", help="Add to an existing memory (same-id scenes are replaced)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory's scenes and meta."),
) -> None:
    """Import a JSON + safetensors memory folder into a database memory (also the migration of an existing memory
    folder). One transaction: the destination gets every scene or, on an error or a kill, none."""
    from frame_retrieval.memory.db import import_folder

    if append and force:
        fail("--append and --force exclude each other: --append adds to the memory, --force replaces it; pass one.")
    try:
        store = import_folder(folder, dest, append=append, force=force, progress=progress_enabled())
    except (ValueError, OSError) as e:
        fail(str(e))
    try:
        typer.echo(f"Imported {folder} into {store.location}: {len(store)} scene(s) now.")
    finally:
        store.close()

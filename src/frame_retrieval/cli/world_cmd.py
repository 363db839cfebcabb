"""`frame world ...` commands."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from frame_retrieval.cli._checks import check_out_dir
from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=True)


@app.command("build")
def build(
    size: str = typer.Option("full", "--size", help="World size: 'full' (168 houses) or 'small' (24 houses)."),
    seed: int = typer.Option(0, "--seed", help="Random seed (same seed, same world)."),
    out: Path = typer.Option(..., "--out", help="Output folder (a memory root plus world.json, assets.json, text tower)."),
    force: bool = typer.Option(False, "--force", help="Write into a non-empty folder that holds no world."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    """Build the embedded synthetic world (deterministic for a seed)."""
    from frame_retrieval.world import N_HOUSES, WorldError, build_world, read_world_meta

    if size not in N_HOUSES:
        fail(f"Unknown --size {size!r}; allowed: {', '.join(N_HOUSES)}.")
    if seed < 0:
        fail(f"--seed must be >= 0; got {seed}.")
    check_out_dir(out)
    t0 = time.perf_counter()
    try:
        path = build_world(size, seed, out, progress=progress_enabled(), force=force)  # type: ignore[arg-type]
    except WorldError as exc:
        fail(str(exc))
    seconds = time.perf_counter() - t0
    meta = read_world_meta(path)
    c = meta["counts"]
    summary = {
        "world": str(path),
        "name": meta["name"],
        "synthetic": True,
        "size": size,
        "seed": seed,
        "version": meta["version"],
        "houses": c["houses"],
        "objects": c["objects"],
        "objects_per_house": round(c["objects"] / max(c["houses"], 1), 1),
        "rooms_per_house": round(c["rooms"] / max(c["houses"], 1), 2),
        "assets": c["assets"],
        "assets_used": c["assets_used"],
        "seconds": round(seconds, 1),
    }
    if json_out:
        print_json(summary)
        return
    typer.echo(
        f"Built synthetic world '{meta['name']}' (size {size}, seed {seed}, v{meta['version']}) in {seconds:.1f} s: "
        f"{c['houses']} houses, {c['objects']} objects ({summary['objects_per_house']} per house, "
        f"{summary['rooms_per_house']} rooms per house), {c['assets']} assets ({c['assets_used']} used) -> {path}"
    )


@app.command("info")
def info(
    world: Path = typer.Option(..., "--world", help="A world folder made by `frame world build`."),
) -> None:
    """Print a world's world.json as one JSON object."""
    from frame_retrieval.world import WorldError, read_world_meta

    try:
        print_json(read_world_meta(world))
    except WorldError as exc:
        fail(str(exc))

"""`frame import ...` commands: turn real scene data into scene memories."""

from __future__ import annotations

from pathlib import Path

import typer

from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=True)


@app.command("hssd-mini")
def hssd_mini(
    scenes: Path = typer.Option(..., "--scenes", help="The hssd-mini 'scenes' folder (<scene>.json per house)."),
    captions: Path = typer.Option(..., "--captions", help="The captions file (asset key -> one sentence)."),
    out: Path = typer.Option(..., "--out", help="The memory root to write (must be empty unless --force)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec (default: bundled MiniLM)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory root at --out."),
    part_captions: bool = typer.Option(
        True, "--part-captions/--no-part-captions",
        help="Give a <hash>_part_<N> object its base asset's caption when it has none of its own.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    """Import hssd-mini houses as text-only scene memories (one per house) and print the summary."""
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers.hssd_mini import import_hssd_mini

    try:
        summary = import_hssd_mini(scenes, captions, out, text_encoder=text_encoder, force=force,
                                   part_captions=part_captions, progress=progress_enabled())
    except (ValueError, OSError, EncoderError) as exc:
        fail(str(exc))
    if as_json:
        print_json(summary.to_dict())
    else:
        typer.echo(summary.render())

"""`frame import ...` commands: turn real scene data into scene memories."""

from __future__ import annotations

from pathlib import Path

import typer

from frame_retrieval.cli._checks import check_memory_out, limits_from_options, os_error_message
from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=True)

_OUT_HELP = (
    "Where to write the memory: a folder (it then holds memory.db), an SQLite file (*.db) or a postgresql:// URL"
)
_FORCE_HELP = "Replace the memory at --out (one transaction: the old one stays until the new one is complete)."
_APPEND_HELP = "Add the scenes to the memory at --out (created when absent); with --force, same-id scenes are replaced."
_LIMIT_HELP = "Limits (defaults and variables: docs/importers.md, 'Input limits')"


@app.command("hssd-mini")
def hssd_mini(
    scenes: Path = typer.Option(..., "--scenes", help="The hssd-mini 'scenes' folder (<scene>.json per house)."),
    captions: Path = typer.Option(..., "--captions", help="The captions file (asset key -> one sentence)."),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec (default: bundled MiniLM)."),
    force: bool = typer.Option(False, "--force", help=_FORCE_HELP),
    part_captions: bool = typer.Option(
        True, "--part-captions/--no-part-captions",
        help="Give a <hash>_part_<N> object its base asset's caption when it has none of its own.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    """Import hssd-mini houses as text-only scene memories (one per house) and print the summary."""
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers.hssd_mini import import_hssd_mini

    check_memory_out(out)
    try:
        summary = import_hssd_mini(scenes, captions, out, text_encoder=text_encoder, force=force,
                                   part_captions=part_captions, progress=progress_enabled())
    except (ValueError, OSError, EncoderError) as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(summary.to_dict())
    else:
        typer.echo(summary.render())


@app.command("json")
def json_scene_graphs(
    file: Path = typer.Option(
        ..., "--file", help="Scene graphs: SCENES.json ({\"scenes\": [...]}), SCENES.jsonl (one scene per line) "
        "or a folder of one .json file per scene. Format: docs/importers.md."
    ),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force/--append)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec for captions (default: MiniLM)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory root (with --append: same-id scenes)."),
    append: bool = typer.Option(False, "--append", help=_APPEND_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    max_input_bytes: int | None = typer.Option(
        None, "--max-input-bytes", help=f"Largest input file in bytes (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}."
    ),
    max_json_depth: int | None = typer.Option(
        None, "--max-json-depth", help="Deepest JSON nesting accepted (else FRAME_MAX_JSON_DEPTH, 64)."
    ),
    max_elements: int | None = typer.Option(
        None, "--max-elements", help="Most objects in one scene (else FRAME_MAX_ELEMENTS, 1e7)."
    ),
) -> None:
    """Import your own scene graphs from plain JSON (validated strictly) and print the summary."""
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers.plain_json import import_scene_graphs

    limits = limits_from_options(max_input_bytes=max_input_bytes, max_json_depth=max_json_depth,
                                 max_elements=max_elements)
    check_memory_out(out)
    try:
        report = import_scene_graphs(file, out, text_encoder=text_encoder, force=force, append=append,
                                     progress=progress_enabled(), limits=limits)
    except (ValueError, OSError, EncoderError) as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(report.to_dict())
    else:
        typer.echo(report.render())


@app.command("conceptgraphs")
def conceptgraphs(
    pkl: Path = typer.Option(..., "--pkl", help="A ConceptGraphs map: pcd_saves/full_pcd_*.pkl.gz (read without "
                             "running code: numpy arrays and builtin containers only)."),
    scene_id: str = typer.Option(..., "--scene-id", help="The scene's id in the memory (e.g. replica_room0)."),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force/--append)."),
    captions: Path = typer.Option(None, "--captions", help="Optional JSON: object index -> caption."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec for captions (default: MiniLM)."),
    up_axis: str = typer.Option("z", "--up-axis", help="The map's vertical axis: z (stored as is) or y."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory root (with --append: the scene)."),
    append: bool = typer.Option(False, "--append", help=_APPEND_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    max_input_bytes: int | None = typer.Option(
        None, "--max-input-bytes",
        help=f"Most bytes the pickle may have once decompressed (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}.",
    ),
    max_elements: int | None = typer.Option(
        None, "--max-elements", help="Most items the pickle may build by constructor calls (else FRAME_MAX_ELEMENTS, 1e7)."
    ),
    max_array_bytes: int | None = typer.Option(
        None, "--max-array-bytes", help="Most bytes of arrays/buffers the pickle may allocate (else FRAME_MAX_ARRAY_BYTES, 2e9)."
    ),
) -> None:
    """Import one ConceptGraphs map as a scene memory and print the summary."""
    import pickle

    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers.conceptgraphs import import_conceptgraphs

    if up_axis not in ("z", "y"):
        fail(f"--up-axis must be 'z' or 'y'; got {up_axis!r}.")
    limits = limits_from_options(max_input_bytes=max_input_bytes, max_elements=max_elements,
                                 max_array_bytes=max_array_bytes)
    check_memory_out(out)
    try:
        report = import_conceptgraphs(pkl, scene_id, out, captions_file=captions, text_encoder=text_encoder,
                                      force=force, append=append, up_axis=up_axis,  # type: ignore[arg-type]
                                      progress=progress_enabled(), limits=limits)
    except (ValueError, OSError, EncoderError, pickle.UnpicklingError) as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(report.to_dict())
    else:
        typer.echo(report.render())

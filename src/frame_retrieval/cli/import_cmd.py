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
    file: Path = typer.Option(None, "--file", help="A ConceptGraphs map: pcd_saves/full_pcd_*.pkl.gz (a pickle, read "
                              "without running code) or an obj_json_<suffix>.json export (by the .json suffix)."),
    pkl: Path = typer.Option(None, "--pkl", help="Same as --file, for a .pkl.gz map (kept for older scripts)."),
    scene_id: str = typer.Option(None, "--scene-id", help="The scene's id in the memory (default: the file name)."),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force/--append)."),
    captions: Path = typer.Option(None, "--captions", help="Pickle maps only: optional JSON object index -> caption."),
    edges: Path = typer.Option(None, "--edges", help="obj_json only: the edge_json_<suffix>.json file (default: the "
                               "sibling of --file when present)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec for captions (default: MiniLM)."),
    up_axis: str = typer.Option("z", "--up-axis", help="The map's vertical axis: z (stored as is) or y."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory root (with --append: the scene)."),
    append: bool = typer.Option(False, "--append", help=_APPEND_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    max_input_bytes: int | None = typer.Option(
        None, "--max-input-bytes",
        help=f"Most bytes the input may have once decompressed (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}.",
    ),
    max_elements: int | None = typer.Option(
        None, "--max-elements", help="Most items the pickle may build by constructor calls (else FRAME_MAX_ELEMENTS, 1e7)."
    ),
    max_array_bytes: int | None = typer.Option(
        None, "--max-array-bytes", help="Most bytes of arrays/buffers the pickle may allocate (else FRAME_MAX_ARRAY_BYTES, 2e9)."
    ),
) -> None:
    """Import one ConceptGraphs map (pickle or obj_json export) as a scene memory and print the summary."""
    import pickle

    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers._common import default_scene_id
    from frame_retrieval.importers.conceptgraphs import import_conceptgraphs
    from frame_retrieval.importers.conceptgraphs_json import import_conceptgraphs_json

    if file is not None and pkl is not None:
        fail("give the map once: --file F (a .pkl.gz map or an obj_json .json export) or --pkl F, not both.")
    src = file if file is not None else pkl
    if src is None:
        fail("no map given: pass --file F (a pcd_saves/full_pcd_*.pkl.gz map or an obj_json_<suffix>.json export).")
    if up_axis not in ("z", "y"):
        fail(f"--up-axis must be 'z' or 'y'; got {up_axis!r}.")
    is_json = src.name.lower().endswith(".json")
    if is_json and captions is not None:
        fail("--captions is for pickle maps; an obj_json export carries its captions in 'object_caption'.")
    if not is_json and edges is not None:
        fail("--edges is for obj_json exports (.json); a pickle map is imported without edges.")
    limits = limits_from_options(max_input_bytes=max_input_bytes, max_elements=max_elements,
                                 max_array_bytes=max_array_bytes)
    check_memory_out(out)
    try:
        if is_json:
            report = import_conceptgraphs_json(src, out, scene_id=scene_id, edges_file=edges, text_encoder=text_encoder,
                                               force=force, append=append, up_axis=up_axis,
                                               progress=progress_enabled(), limits=limits)
        else:
            report = import_conceptgraphs(src, scene_id or default_scene_id(src), out, captions_file=captions,
                                          text_encoder=text_encoder, force=force, append=append,
                                          up_axis=up_axis, progress=progress_enabled(), limits=limits)
    except (ValueError, OSError, EncoderError, pickle.UnpicklingError) as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(report.to_dict())
    else:
        typer.echo(report.render())


@app.command("spark-dsg")
def spark_dsg(
    file: Path = typer.Option(..., "--file", help="A Hydra / Spark-DSG scene graph saved as JSON (DynamicSceneGraph.save)."),
    labels: Path = typer.Option(None, "--labels", help="Label map: semantic label -> name (.json, .csv or Hydra's "
                                "label-space .yaml; format: docs/importers.md). Without it categories are unknown."),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force/--append)."),
    scene_id: str = typer.Option(None, "--scene-id", help="The scene's id in the memory (default: the file name)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec for the label names (default: MiniLM)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory root (with --append: the scene)."),
    append: bool = typer.Option(False, "--append", help="Add the scene to the memory root at --out."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    max_input_bytes: int | None = typer.Option(
        None, "--max-input-bytes", help=f"Largest input file in bytes (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}."
    ),
    max_json_depth: int | None = typer.Option(
        None, "--max-json-depth", help="Deepest JSON nesting accepted (else FRAME_MAX_JSON_DEPTH, 64)."
    ),
    max_elements: int | None = typer.Option(
        None, "--max-elements", help="Most nodes + edges in the graph (else FRAME_MAX_ELEMENTS, 1e7)."
    ),
) -> None:
    """Import a Hydra / Spark-DSG scene graph (JSON) as one scene memory and print the summary."""
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers.spark_dsg import import_spark_dsg

    limits = limits_from_options(max_input_bytes=max_input_bytes, max_json_depth=max_json_depth,
                                 max_elements=max_elements)
    check_memory_out(out)
    try:
        report = import_spark_dsg(file, out, labels_file=labels, scene_id=scene_id, text_encoder=text_encoder,
                                  force=force, append=append, progress=progress_enabled(), limits=limits)
    except (ValueError, OSError, EncoderError) as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(report.to_dict())
    else:
        typer.echo(report.render())


@app.command("hssd-hab")
def hssd_hab(
    dataset: Path = typer.Option(..., "--dataset", help="The hssd-hab dataset folder (scenes/, objects/, semantics/)."),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force/--append)."),
    scenes: str = typer.Option(None, "--scenes", help="Comma-separated scene ids (default: every scenes/*.scene_instance.json)."),
    semantics: Path = typer.Option(None, "--semantics", help="The semantics CSV (default: DATASET/semantics/objects.csv)."),
    captions: Path = typer.Option(None, "--captions", help="JSON asset key -> caption (e.g. hssd-mini's asset_captions.json)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec for captions (default: MiniLM)."),
    skip_broken: bool = typer.Option(False, "--skip-broken", help="Skip (and count) objects whose config or GLB cannot "
                                     "be read, instead of refusing the import."),
    force: bool = typer.Option(False, "--force", help="Replace an existing memory root (with --append: same-id scenes)."),
    append: bool = typer.Option(False, "--append", help="Add the scenes to the memory root at --out."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    max_input_bytes: int | None = typer.Option(
        None, "--max-input-bytes", help=f"Largest input file (JSON, CSV, GLB) in bytes (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}."
    ),
    max_json_depth: int | None = typer.Option(
        None, "--max-json-depth", help="Deepest JSON nesting accepted (else FRAME_MAX_JSON_DEPTH, 64)."
    ),
    max_elements: int | None = typer.Option(
        None, "--max-elements", help="Most object instances in one scene (else FRAME_MAX_ELEMENTS, 1e7)."
    ),
) -> None:
    """Import HSSD-hab scenes (scene instances, object configs, GLB assets, semantics CSV) and print the summary."""
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.importers.hssd_hab import import_hssd_hab

    limits = limits_from_options(max_input_bytes=max_input_bytes, max_json_depth=max_json_depth,
                                 max_elements=max_elements)
    check_memory_out(out)
    ids = [s.strip() for s in scenes.split(",") if s.strip()] if scenes else None
    try:
        report = import_hssd_hab(dataset, out, scene_ids=ids, semantics=semantics, captions_file=captions,
                                 text_encoder=text_encoder, force=force, append=append, skip_broken=skip_broken,
                                 progress=progress_enabled(), limits=limits)
    except (ValueError, OSError, EncoderError) as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(report.to_dict())
    else:
        typer.echo(report.render())

"""`frame import ...` commands: turn real scene data into scene memories."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli._checks import check_memory_out, limits_from_options, os_error_message
from frame_retrieval.cli.common import fail, print_json, progress_enabled
from frame_retrieval.limits import InputLimits

app = typer.Typer(no_args_is_help=True)

_OUT_HELP = (
    "Where to write the memory: a folder (it then holds memory.db), an SQLite file (*.db) or a postgresql:// URL"
)
_OUT_APPEND_HELP = _OUT_HELP + " (must hold no memory unless --force/--append)."
_ENCODER_HELP = "Text encoder spec for captions (default: MiniLM)."
_FORCE_HELP = "Replace the memory at --out (one transaction: the old one stays until the new one is complete)."
_FORCE_SCENES_HELP = "Replace an existing memory root (with --append: same-id scenes)."
_FORCE_SCENE_HELP = "Replace an existing memory root (with --append: the scene)."
_APPEND_HELP = "Add the scenes to the memory at --out (created when absent); with --force, same-id scenes are replaced."
_JSON_HELP = "Print the summary as one JSON object."
_LIMIT_HELP = "Limits (defaults and variables: docs/importers.md, 'Input limits')"
_INPUT_FILE_HELP = f"Largest input file in bytes (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}."
_JSON_DEPTH_HELP = "Deepest JSON nesting accepted (else FRAME_MAX_JSON_DEPTH, 64)."


def _option(name: str, annotation: Any, default: Any, help: str) -> inspect.Parameter:
    """A keyword parameter ``name`` that typer shows as the option ``--<name with dashes>``."""
    flag = "--json" if name == "as_json" else "--" + name.replace("_", "-")
    return inspect.Parameter(
        name, inspect.Parameter.KEYWORD_ONLY, annotation=annotation, default=typer.Option(default, flag, help=help)
    )


def _writing_options(*, force: str, append: str, **limits: str) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Give an import command the options it shares with the others, after its own: ``--force``, ``--append``,
    ``--json`` and the input limits named in ``limits`` (``max_input_bytes=HELP``, ..., in the order given).

    Each argument is the option's help text. The command takes their values as ``**opts`` (:meth:`_Writing.of`).
    """
    shared = [
        _option("force", bool, False, force),
        _option("append", bool, False, append),
        _option("as_json", bool, False, _JSON_HELP),
    ]
    shared += [_option(name, int | None, None, text) for name, text in limits.items()]

    def add(command: Callable[..., None]) -> Callable[..., None]:
        sig = inspect.signature(command)
        own = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        command.__signature__ = sig.replace(parameters=[*own, *shared])  # type: ignore[attr-defined]
        return command

    return add


@dataclass(frozen=True)
class _Writing:
    """The values of the options :func:`_writing_options` adds to a command."""

    force: bool
    append: bool
    as_json: bool
    limit_options: dict[str, int | None]

    @classmethod
    def of(cls, opts: Mapping[str, Any]) -> _Writing:
        """From the command's ``**opts``."""
        limit_options = {k: v for k, v in opts.items() if k.startswith("max_")}
        return cls(bool(opts["force"]), bool(opts["append"]), bool(opts["as_json"]), limit_options)

    def limits(self) -> InputLimits:
        """The input limits: the environment's, overridden by the options given; a bad value ends the command."""
        return limits_from_options(**self.limit_options)


def _print_summary(run: Callable[[], Any], as_json: bool, errors: tuple[type[Exception], ...] = ()) -> None:
    """Run an import and print its summary (``--json``: one JSON object); a refusal ends the command.

    A ValueError, OSError, EncoderError or one of ``errors`` is the refusal, printed as ``Error: ...``.
    """
    from frame_retrieval.encoders import EncoderError

    refusals: tuple[type[Exception], ...] = (ValueError, OSError, EncoderError, *errors)
    try:
        summary = run()
    except refusals as exc:
        fail(os_error_message(exc) if isinstance(exc, OSError) and exc.errno else str(exc))
    if as_json:
        print_json(summary.to_dict())
    else:
        typer.echo(summary.render())


@app.command("hssd-mini")
def hssd_mini(
    scenes: Path = typer.Option(..., "--scenes", help="The hssd-mini 'scenes' folder (<scene>.json per house)."),
    captions: Path = typer.Option(..., "--captions", help="The captions file (asset key -> one sentence)."),
    out: str = typer.Option(..., "--out", help=_OUT_HELP + " (must hold no memory unless --force)."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Text encoder spec (default: bundled MiniLM)."),
    force: bool = typer.Option(False, "--force", help=_FORCE_HELP),
    part_captions: bool = typer.Option(
        True,
        "--part-captions/--no-part-captions",
        help="Give a <hash>_part_<N> object its base asset's caption when it has none of its own.",
    ),
    as_json: bool = typer.Option(False, "--json", help=_JSON_HELP),
) -> None:
    """Import hssd-mini houses as text-only scene memories (one per house) and print the summary."""
    from frame_retrieval.importers.hssd_mini import import_hssd_mini

    check_memory_out(out)
    _print_summary(
        lambda: import_hssd_mini(
            scenes,
            captions,
            out,
            text_encoder=text_encoder,
            force=force,
            part_captions=part_captions,
            progress=progress_enabled(),
        ),
        as_json,
    )


@app.command("json")
@_writing_options(
    force=_FORCE_SCENES_HELP,
    append=_APPEND_HELP,
    max_input_bytes=_INPUT_FILE_HELP,
    max_json_depth=_JSON_DEPTH_HELP,
    max_elements="Most objects in one scene (else FRAME_MAX_ELEMENTS, 1e7).",
)
def json_scene_graphs(
    file: Path = typer.Option(
        ...,
        "--file",
        help='Scene graphs: SCENES.json ({"scenes": [...]}), SCENES.jsonl (one scene per line) '
        "or a folder of one .json file per scene. Format: docs/importers.md.",
    ),
    out: str = typer.Option(..., "--out", help=_OUT_APPEND_HELP),
    text_encoder: str = typer.Option(None, "--text-encoder", help=_ENCODER_HELP),
    **opts: Any,
) -> None:
    """Import your own scene graphs from plain JSON (validated strictly) and print the summary."""
    from frame_retrieval.importers.plain_json import import_scene_graphs

    w = _Writing.of(opts)
    limits = w.limits()
    check_memory_out(out)
    _print_summary(
        lambda: import_scene_graphs(
            file,
            out,
            text_encoder=text_encoder,
            force=w.force,
            append=w.append,
            progress=progress_enabled(),
            limits=limits,
        ),
        w.as_json,
    )


@app.command("conceptgraphs")
@_writing_options(
    force=_FORCE_SCENE_HELP,
    append=_APPEND_HELP,
    max_input_bytes=f"Most bytes the input may have once decompressed (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}.",
    max_elements="Most items the pickle may build by constructor calls (else FRAME_MAX_ELEMENTS, 1e7).",
    max_array_bytes="Most bytes of arrays/buffers the pickle may allocate (else FRAME_MAX_ARRAY_BYTES, 2e9).",
)
def conceptgraphs(
    file: Path = typer.Option(
        None,
        "--file",
        help="A ConceptGraphs map: pcd_saves/full_pcd_*.pkl.gz (a pickle, read "
        "without running code) or an obj_json_<suffix>.json export (by the .json suffix).",
    ),
    pkl: Path = typer.Option(None, "--pkl", help="Same as --file, for a .pkl.gz map (kept for older scripts)."),
    scene_id: str = typer.Option(None, "--scene-id", help="The scene's id in the memory (default: the file name)."),
    out: str = typer.Option(..., "--out", help=_OUT_APPEND_HELP),
    captions: Path = typer.Option(None, "--captions", help="Pickle maps only: optional JSON object index -> caption."),
    edges: Path = typer.Option(
        None,
        "--edges",
        help="obj_json only: the edge_json_<suffix>.json file (default: the sibling of --file when present).",
    ),
    text_encoder: str = typer.Option(None, "--text-encoder", help=_ENCODER_HELP),
    up_axis: str = typer.Option("z", "--up-axis", help="The map's vertical axis: z (stored as is) or y."),
    **opts: Any,
) -> None:
    """Import one ConceptGraphs map (pickle or obj_json export) as a scene memory and print the summary."""
    import pickle

    from frame_retrieval.importers._common import default_scene_id
    from frame_retrieval.importers.conceptgraphs import import_conceptgraphs
    from frame_retrieval.importers.conceptgraphs_json import import_conceptgraphs_json

    w = _Writing.of(opts)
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
    limits = w.limits()
    check_memory_out(out)

    def run() -> Any:
        if is_json:
            return import_conceptgraphs_json(
                src,
                out,
                scene_id=scene_id,
                edges_file=edges,
                text_encoder=text_encoder,
                force=w.force,
                append=w.append,
                up_axis=up_axis,
                progress=progress_enabled(),
                limits=limits,
            )
        return import_conceptgraphs(
            src,
            scene_id or default_scene_id(src),
            out,
            captions_file=captions,
            text_encoder=text_encoder,
            force=w.force,
            append=w.append,
            up_axis=up_axis,
            progress=progress_enabled(),
            limits=limits,
        )

    _print_summary(run, w.as_json, (pickle.UnpicklingError,))


@app.command("spark-dsg")
@_writing_options(
    force=_FORCE_SCENE_HELP,
    append="Add the scene to the memory root at --out.",
    max_input_bytes=_INPUT_FILE_HELP,
    max_json_depth=_JSON_DEPTH_HELP,
    max_elements="Most nodes + edges in the graph (else FRAME_MAX_ELEMENTS, 1e7).",
)
def spark_dsg(
    file: Path = typer.Option(
        ..., "--file", help="A Hydra / Spark-DSG scene graph saved as JSON (DynamicSceneGraph.save)."
    ),
    labels: Path = typer.Option(
        None,
        "--labels",
        help="Label map: semantic label -> name (.json, .csv or Hydra's "
        "label-space .yaml; format: docs/importers.md). Without it categories are unknown.",
    ),
    out: str = typer.Option(..., "--out", help=_OUT_APPEND_HELP),
    scene_id: str = typer.Option(None, "--scene-id", help="The scene's id in the memory (default: the file name)."),
    text_encoder: str = typer.Option(
        None, "--text-encoder", help="Text encoder spec for the label names (default: MiniLM)."
    ),
    **opts: Any,
) -> None:
    """Import a Hydra / Spark-DSG scene graph (JSON) as one scene memory and print the summary."""
    from frame_retrieval.importers.spark_dsg import import_spark_dsg

    w = _Writing.of(opts)
    limits = w.limits()
    check_memory_out(out)
    _print_summary(
        lambda: import_spark_dsg(
            file,
            out,
            labels_file=labels,
            scene_id=scene_id,
            text_encoder=text_encoder,
            force=w.force,
            append=w.append,
            progress=progress_enabled(),
            limits=limits,
        ),
        w.as_json,
    )


@app.command("hssd-hab")
@_writing_options(
    force=_FORCE_SCENES_HELP,
    append="Add the scenes to the memory root at --out.",
    max_input_bytes=f"Largest input file (JSON, CSV, GLB) in bytes (else FRAME_MAX_INPUT_BYTES, 1e9). {_LIMIT_HELP}.",
    max_json_depth=_JSON_DEPTH_HELP,
    max_elements="Most object instances in one scene (else FRAME_MAX_ELEMENTS, 1e7).",
)
def hssd_hab(
    dataset: Path = typer.Option(..., "--dataset", help="The hssd-hab dataset folder (scenes/, objects/, semantics/)."),
    out: str = typer.Option(..., "--out", help=_OUT_APPEND_HELP),
    scenes: str = typer.Option(
        None, "--scenes", help="Comma-separated scene ids (default: every scenes/*.scene_instance.json)."
    ),
    semantics: Path = typer.Option(
        None, "--semantics", help="The semantics CSV (default: DATASET/semantics/objects.csv)."
    ),
    captions: Path = typer.Option(
        None, "--captions", help="JSON asset key -> caption (e.g. hssd-mini's asset_captions.json)."
    ),
    text_encoder: str = typer.Option(None, "--text-encoder", help=_ENCODER_HELP),
    skip_broken: bool = typer.Option(
        False,
        "--skip-broken",
        help="Skip (and count) objects whose config or GLB cannot be read, instead of refusing the import.",
    ),
    **opts: Any,
) -> None:
    """Import HSSD-hab scenes (scene instances, object configs, GLB assets, semantics CSV) and print the summary."""
    from frame_retrieval.importers.hssd_hab import import_hssd_hab

    w = _Writing.of(opts)
    limits = w.limits()
    check_memory_out(out)
    ids = [s.strip() for s in scenes.split(",") if s.strip()] if scenes else None
    _print_summary(
        lambda: import_hssd_hab(
            dataset,
            out,
            scene_ids=ids,
            semantics=semantics,
            captions_file=captions,
            text_encoder=text_encoder,
            force=w.force,
            append=w.append,
            skip_broken=skip_broken,
            progress=progress_enabled(),
            limits=limits,
        ),
        w.as_json,
    )

"""`frame bench ...`: the paper's evaluation end to end (the project's main job), and `frame bench report`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli._checks import check_out_dir
from frame_retrieval.cli.common import fail, print_json, progress_enabled
from frame_retrieval.methods.settings import QUICK_EPOCHS

app = typer.Typer(no_args_is_help=False, invoke_without_command=True)


@app.callback()
def bench(
    ctx: typer.Context,
    world: Path = typer.Option(None, "--world", help="A world / memory folder (its protocol is built in DIR/protocol)."),
    protocol: Path = typer.Option(None, "--protocol", help="A protocol folder (frame protocol build)."),
    methods: str = typer.Option(None, "--methods", help="Comma-separated method names (default: all that need no LLM)."),
    out: Path = typer.Option(None, "--out", help="Results folder (default: runs/bench-full or runs/bench-quick)."),
    quick: bool = typer.Option(False, "--quick", help=f"Small world and {QUICK_EPOCHS} epochs: a smoke run of a few minutes."),
    splits: str = typer.Option("test", "--splits", help="Splits to evaluate: test (the paper's table), val, or val,test."),
    seed: int = typer.Option(0, "--seed", help="Seed of the world, protocol and every fit."),
    epochs: int = typer.Option(None, "--epochs", help="Override the epochs of every learned method."),
    text_encoder: str = typer.Option(None, "--text-encoder", help="Query text encoder spec (default: the memory's, MiniLM)."),
    rerun: bool = typer.Option(False, "--rerun", help="Recompute results even when up to date."),
    as_json: bool = typer.Option(False, "--json", help="Print the main table as one JSON object."),
) -> None:
    """Run the paper's evaluation: fit every method, rank every test pair, write results and the report.

    With no --world/--protocol it builds (or reuses) the full embedded synthetic world in $FRAME_HOME.
    """
    if ctx.invoked_subcommand is not None:
        return
    from frame_retrieval._deps import require
    from frame_retrieval.bench.harness import BenchConfig
    from frame_retrieval.bench.inputs import resolve_protocol
    from frame_retrieval.bench.run import bench as run
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.methods.registry import parse_method_list

    if world is not None and protocol is not None:
        fail("Give either --world or --protocol, not both.")
    progress = progress_enabled()
    require("matplotlib", "bench", "the report's plots")  # before minutes of fitting, not after
    try:
        names = parse_method_list(methods) if methods else None
        cfg = BenchConfig(splits=tuple(s.strip() for s in splits.split(",") if s.strip()), quick=quick, epochs=epochs,
                          seed=seed, text_encoder=text_encoder, only_missing=not rerun, progress=progress)
    except (KeyError, ValueError) as exc:
        fail(str(exc))
    check_out_dir(out)
    results = out or Path("runs") / ("bench-quick" if quick else "bench-full")
    try:
        proto = resolve_protocol(world, protocol, quick, seed, progress, say=lambda m: typer.echo(m, err=True))
        done = run(proto, results, cfg, names, on_method=lambda m, s: typer.echo(f"[{m}] {s}", err=True))
    except (ValueError, FileNotFoundError, EncoderError) as exc:
        fail(str(exc))
    if as_json and done.kfold:
        from frame_retrieval.bench.kfold import kfold_json

        print_json({**kfold_json(done.report), "results": str(results)})
    elif as_json:
        rep = done.report
        print_json({"methods": rep["methods"], "per_class": rep["per_class"], "synthetic": rep.get("synthetic"),
                    "results": str(results)})
    else:
        typer.echo((Path(results) / "report.md").read_text())
        if not done.kfold:
            typer.echo(f"Results and plots in {results}/ (report.md, report.json, per_scene_p1.png, "
                       "per_class_p1.png)", err=True)


@app.command("report")
def report(
    results: Path = typer.Option(..., "--results", help="A results folder written by `frame bench`."),
    probes: list[Path] = typer.Option(None, "--probes", help="Probe folder(s) whose report.json to include."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    split: str = typer.Option("test", "--split", help="The split of the main table: test (the paper's) or val."),
) -> None:
    """Re-render the report (Markdown, JSON, PNG plots) from result files, without rerunning anything."""
    from frame_retrieval.bench.harness import probe_reports_in
    from frame_retrieval.bench.report import render_report

    if not results.is_dir():
        fail(f"Results folder {results} does not exist; run `frame bench --out {results}` first.")
    from frame_retrieval.bench.kfold import kfold_json, kfold_protocol_of, render_kfold_report

    kfold = kfold_protocol_of(results)
    if kfold is not None:  # k-fold results (real data): mean ± std over folds, material table apart
        try:
            krep = render_kfold_report(results, kfold)
        except (ValueError, FileNotFoundError) as exc:
            fail(str(exc))
        if as_json:
            print_json(kfold_json(krep))
        else:
            typer.echo((results / "report.md").read_text())
        return
    reps: Any = list(probes) if probes else (probe_reports_in(results) or None)
    try:
        rep = render_report(results, probe_reports=reps, split=split)
    except (ValueError, FileNotFoundError) as exc:
        fail(str(exc))
    if as_json:
        print_json({"methods": rep["methods"], "per_class": rep["per_class"]})
    else:
        typer.echo((results / "report.md").read_text())

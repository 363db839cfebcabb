"""`frame bench ...`: the paper's evaluation end to end (the project's main job), and `frame bench report`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import typer

from frame_retrieval.cli._checks import check_out_dir
from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=False, invoke_without_command=True)

#: Epochs for every learned method under --quick (the paper: probes 80, bi/cross-encoder 60).
QUICK_EPOCHS = 30


def frame_home() -> Path:
    """Where `frame bench` keeps the worlds and protocols it builds: $FRAME_HOME or ~/.cache/frame-retrieval."""
    return Path(os.environ.get("FRAME_HOME", Path.home() / ".cache" / "frame-retrieval"))


def ensure_default_protocol(size: str, seed: int, progress: bool) -> Path:
    """Build (or reuse) the embedded world of ``size`` and its protocol; return the protocol folder."""
    from frame_retrieval.protocol import build_protocol
    from frame_retrieval.protocol.model import Protocol
    from frame_retrieval.world import GENERATOR_VERSION
    from frame_retrieval.world.build import build_world, is_world, read_world_meta

    home = frame_home()
    world = home / "worlds" / f"{size}-seed{seed}"
    proto = home / "protocols" / f"{size}-seed{seed}"
    stale = is_world(world) and read_world_meta(world).get("version") != GENERATOR_VERSION
    if not is_world(world) or stale:
        why = " (the stored one is from another generator version)" if stale else ""
        typer.echo(f"Building the embedded synthetic world ({size}, seed {seed}) in {world}{why} ...", err=True)
        build_world(size, seed, world, progress=progress, force=True)  # type: ignore[arg-type]
    try:
        p = Protocol.load(proto)
        from frame_retrieval.memory.db import location_key, open_reader

        if p.memory_root is None or location_key(p.memory_root) != location_key(world):
            raise ValueError("protocol built on another memory")
        if p.memory_hash is not None and p.memory_hash != open_reader(world).content_hash():
            raise ValueError("protocol built on an earlier version of the memory")
    except (ValueError, OSError):
        typer.echo(f"Building the protocol in {proto} ...", err=True)
        build_protocol(world, proto, seed=seed)
    return proto


def _protocol_from_world(world: Path, seed: int) -> Path:
    from frame_retrieval.protocol import build_protocol

    proto = world / "protocol"
    if not (proto / "protocol.json").exists():
        build_protocol(world, proto, seed=seed)
    return proto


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
    from frame_retrieval.bench.harness import BenchConfig, probe_reports_in, run_bench
    from frame_retrieval.bench.report import render_report
    from frame_retrieval.encoders import EncoderError
    from frame_retrieval.methods.registry import parse_method_list

    if world is not None and protocol is not None:
        fail("Give either --world or --protocol, not both.")
    progress = progress_enabled()
    from frame_retrieval._deps import require

    require("matplotlib", "bench", "the report's plots")  # before minutes of fitting, not after
    try:
        names = parse_method_list(methods) if methods else None
    except (KeyError, ValueError) as exc:
        fail(str(exc))
    split_list = tuple(s.strip() for s in splits.split(",") if s.strip())
    bad = [s for s in split_list if s not in ("val", "test")]
    if bad or not split_list:
        fail(f"--splits takes 'val', 'test' or 'val,test'; got {splits!r}.")
    check_out_dir(out)
    try:
        if protocol is not None:
            proto = protocol
        elif world is not None:
            from frame_retrieval.memory.db import is_memory

            if not is_memory(world):
                fail(f"{world} is not a world or memory folder (no memory.db or memory.json). Build one with "
                     "`frame world build`.")
            proto = _protocol_from_world(world, seed)
        else:
            proto = ensure_default_protocol("small" if quick else "full", seed, progress)
        results = out or Path("runs") / ("bench-quick" if quick else "bench-full")
        cfg = BenchConfig(
            splits=split_list,
            quick=quick,
            epochs=epochs if epochs is not None else (QUICK_EPOCHS if quick else None),
            seed=seed,
            text_encoder=text_encoder,
            only_missing=not rerun,
            progress=progress,
        )
        from frame_retrieval.protocol.kfold import is_kfold_protocol

        if is_kfold_protocol(proto):  # issue 5: one run per fold, one report (mean ± std over folds)
            from frame_retrieval.bench.kfold import kfold_json, run_kfold_bench

            krep = run_kfold_bench(proto, names, results, cfg, on_method=lambda m, s: typer.echo(f"[{m}] {s}", err=True))
            if as_json:
                print_json({**kfold_json(krep), "results": str(results)})
            else:
                typer.echo((Path(results) / "report.md").read_text())
            return
        run_bench(proto, names, results, cfg, on_method=lambda m, s: typer.echo(f"[{m}] {s}", err=True))
        main_split = "test" if "test" in split_list else split_list[0]  # the table's split: test unless not run
        rep = render_report(results, probe_reports=probe_reports_in(results) or None, split=main_split)
    except (ValueError, FileNotFoundError, EncoderError) as exc:
        fail(str(exc))
    if as_json:
        print_json({"methods": rep["methods"], "per_class": rep["per_class"], "synthetic": rep.get("synthetic"),
                    "results": str(results)})
    else:
        typer.echo((Path(results) / "report.md").read_text())
        typer.echo(f"Results and plots in {results}/ (report.md, report.json, per_scene_p1.png, per_class_p1.png)", err=True)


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

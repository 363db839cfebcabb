"""`frame probes ...` commands: train, report, cache."""

from __future__ import annotations

from pathlib import Path

import typer

from frame_retrieval._deps import MissingDependencyError
from frame_retrieval.cli._checks import check_out_dir
from frame_retrieval.cli.common import fail, print_json, progress_enabled

app = typer.Typer(no_args_is_help=True)


@app.command("train")
def train(
    protocol: Path = typer.Option(..., "--protocol", help="Protocol directory (frame protocol build)."),
    input_kind: str = typer.Option("vis", "--input", help="Probe input: vis | vt | t (text-only memories)."),
    out: Path = typer.Option(..., "--out", help="Output directory for probes.safetensors, manifest.json, report.json."),
    epochs: int = typer.Option(80, "--epochs", help="Training epochs (paper: 80)."),
    seed: int = typer.Option(0, "--seed", help="Base seed."),
    memory: str | None = typer.Option(
        None, "--memory", help="Memory: a folder, an SQLite file or a postgresql:// URL (default: the protocol's)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary."),
) -> None:
    """Train one probe per attribute on the protocol's asset-disjoint training pool; report validation AP."""
    from frame_retrieval.probes.config import ProbeConfig
    from frame_retrieval.probes.inputs import INPUT_KINDS
    from frame_retrieval.probes.pipeline import train_from_protocol

    if input_kind not in INPUT_KINDS:
        fail(f"--input must be one of {', '.join(INPUT_KINDS)}; got {input_kind!r}.")
    check_out_dir(out)
    try:
        cfg = ProbeConfig(epochs=epochs, seed=seed)
        probes, report = train_from_protocol(protocol, input_kind, out, cfg, progress=progress_enabled(), memory=memory)
    except MissingDependencyError:
        raise  # one install hint, exit code 1 (cli.main.FrameGroup)
    except (ValueError, FileNotFoundError, KeyError, ImportError) as e:
        fail(str(e.args[0]) if e.args else str(e))
    summary = {
        "out": str(out),
        "hash": probes.hash,
        "input_kind": probes.input_kind,
        "input_dim": probes.input_dim,
        "attributes": len(probes.attributes),
        "skipped": probes.skipped,
        "n_train_objects": report["n_train_objects"],
        "train_seconds": report["train_seconds"],
        "groups": {g: r["ap"] for g, r in report["groups"].items()},
    }
    if as_json:
        print_json(summary)
        return
    typer.echo(
        f"Trained {summary['attributes']} probes ({input_kind}, d={probes.input_dim}) on {summary['n_train_objects']} "
        f"objects in {summary['train_seconds']:.1f}s -> {out} (hash {probes.hash[:12]})"
    )
    for a, why in probes.skipped.items():
        typer.echo(f"  no probe for {a}: {why}")
    for g, r in report["groups"].items():
        ap = "-" if r["ap"] is None else f"{r['ap']:.3f}"
        paper = "" if r["paper_ap"] is None else f" (paper {r['paper_ap']:.3f})"
        typer.echo(f"  val AP {g}: {ap}{paper}")


@app.command("report")
def report(
    probes: Path = typer.Option(..., "--probes", help="Probe directory (frame probes train --out)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as one JSON object."),
) -> None:
    """Print the validation AP report saved at training time, beside the paper's figures."""
    from frame_retrieval.probes.model import REPORT_FILE, ProbeSet
    from frame_retrieval.probes.report import format_report

    if not (probes / "manifest.json").is_file():
        fail(f"{probes} is not a probe directory (no manifest.json). Train probes with: frame probes train ...")
    try:
        rep = ProbeSet.load_report(probes)
    except ValueError as e:  # ProbeFormatError: an unreadable report.json
        fail(str(e))
    if rep is None:
        fail(f"{probes} has no {REPORT_FILE}; it is written by `frame probes train` (retrain to get it).")
    if as_json:
        print_json(rep)
    else:
        typer.echo(format_report(rep))


@app.command("cache")
def cache(
    memory: str = typer.Option(..., "--memory", help="Memory: a folder, an SQLite file or a postgresql:// URL."),
    probes: Path = typer.Option(..., "--probes", help="Probe directory."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Eager ingestion: compute and store every scene's probe score cache (only where missing or outdated)."""
    from frame_retrieval.probes.pipeline import cache_memory

    try:
        res = cache_memory(memory, probes, progress=progress_enabled())
    except (ValueError, FileNotFoundError, KeyError) as e:
        fail(str(e.args[0]) if e.args else str(e))
    if as_json:
        print_json(res)
    else:
        typer.echo(f"Cached scores for {res['scenes']} scenes ({res['objects']} objects; {res['computed']} computed).")

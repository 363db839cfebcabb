"""`frame protocol ...` commands: build the retrieval protocol from a world / memory root, and print its statistics."""

from __future__ import annotations

from pathlib import Path

import typer

from frame_retrieval.cli._checks import check_out_dir
from frame_retrieval.cli.common import fail, print_json

app = typer.Typer(no_args_is_help=True)


@app.command("build")
def build(
    out: Path = typer.Option(..., "--out", help="Directory to write the protocol files into."),
    world: Path | None = typer.Option(None, "--world", help="A world directory (= a scene memory root)."),
    memory: str | None = typer.Option(
        None, "--memory", help="A scene memory (same as --world): a folder, an SQLite file or a postgresql:// URL."
    ),
    seed: int = typer.Option(0, "--seed", help="Split seed."),
    folds: int | None = typer.Option(
        None, "--folds", help="Build a k-fold protocol by house with K folds (small real sets, e.g. hssd-mini: 5)."
    ),
    val_scenes: int = typer.Option(1, "--val-scenes", help="With --folds: validation houses per fold."),
) -> None:
    """Build the protocol (split, training pool, pairs, query forms) from labelled scene memories."""
    from frame_retrieval.protocol import build_protocol

    if world is not None and memory is not None and world != Path(memory):
        fail("Give either --world or --memory (they name the same thing), not two different directories.")
    root: Path | str | None = world if world is not None else memory
    if root is None:
        fail("Missing the scene memories: pass --world DIR (a world built by `frame world build`) or --memory DIR.")
    check_out_dir(out)
    if folds is not None:
        _build_kfold(root, out, folds, seed, val_scenes)
        return
    try:
        path = build_protocol(root, out, seed=seed)
    except (ValueError, OSError) as e:  # ProtocolError, the store's MemoryFormatError, unreadable files
        fail(str(e))
    from frame_retrieval.protocol import Protocol

    p = Protocol.load(path)
    c = p.meta["counts"]
    typer.echo(
        f"Protocol written to {path}: scenes {c['scenes']['train']}/{c['scenes']['val']}/{c['scenes']['test']}, "
        f"{c['query_scene_pairs']['val']} val pairs, {c['query_scene_pairs']['test']} test pairs, "
        f"{c['combinations']['train']} training units; the training pool drops {c['train_pool_removed_objects']} "
        f"train objects of {c['objects']['train']}."
    )


def _build_kfold(root: Path | str, out: Path, folds: int, seed: int, val_scenes: int) -> None:
    from frame_retrieval.protocol.kfold import KFoldProtocol, build_kfold_protocol

    try:
        path = build_kfold_protocol(root, out, folds=folds, seed=seed, val_scenes=val_scenes)
    except (ValueError, OSError) as e:
        fail(str(e))
    kp = KFoldProtocol.load(path)
    ev = kp.meta["evaluated_compositions"]
    typer.echo(
        f"k-fold protocol written to {path}: {kp.n_folds} folds over {kp.meta['houses']} houses; evaluated "
        f"compositions: {len(ev['headline'])} headline, {len(ev['material'])} material."
    )
    for f in kp.meta["per_fold"]:
        sp = f["splits"]
        typer.echo(
            f"  fold {f['fold']}: test {', '.join(sp['test'])}; {len(sp['train'])} train / {len(sp['val'])} val "
            f"houses; {f['test_pairs']} test pairs ({len(f['evaluated_compositions']['headline'])} headline + "
            f"{len(f['evaluated_compositions']['material'])} material compositions); pool "
            f"{f['train_pool_objects']} objects; {len(f['dropped_attributes'])} attributes dropped (< "
            f"{kp.meta['min_positives']} positives): {', '.join(f['dropped_attributes']) or 'none'}"
        )


@app.command("stats")
def stats(
    protocol: Path = typer.Option(..., "--protocol", help="A protocol directory written by `frame protocol build`."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (figures under 'rows')."),
) -> None:
    """Print the analogues of the paper's tables 1 and 2, each beside the paper's figure."""
    from frame_retrieval.protocol import Protocol, ProtocolError, protocol_stats, render_stats_text

    try:
        p = Protocol.load(protocol)
    except ProtocolError as e:
        fail(str(e))
    s = protocol_stats(p)
    if as_json:
        print_json(s)
    else:
        typer.echo(render_stats_text(s))

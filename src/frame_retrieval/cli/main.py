"""The ``frame`` console script: a thin typer app; each command group lives in its own module."""

from __future__ import annotations

import logging
import os

import typer

from frame_retrieval.cli import (
    bench_cmd,
    decompose_cmd,
    import_cmd,
    probes_cmd,
    protocol_cmd,
    query_cmd,
    serve_cmd,
    world_cmd,
)

app = typer.Typer(
    name="frame",
    help="FRAME: factored retrieval via attribute readouts for object-centric scene memory.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(world_cmd.app, name="world", help="Build the embedded synthetic world.")
app.add_typer(protocol_cmd.app, name="protocol", help="Build and inspect the retrieval protocol.")
app.add_typer(probes_cmd.app, name="probes", help="Train and report attribute probes.")
app.add_typer(import_cmd.app, name="import", help="Import real scene data into scene memories.")
app.add_typer(bench_cmd.app, name="bench", help="Run the paper's evaluation end to end.")
decompose_cmd.register(app)
query_cmd.register(app)
serve_cmd.register(app)


def main() -> None:
    """Entry point of the ``frame`` console script."""
    logging.basicConfig(level=os.environ.get("FRAME_LOG_LEVEL", "WARNING"), format="%(levelname)s %(name)s: %(message)s")
    app()


if __name__ == "__main__":
    main()

"""The ``frame`` console script: a thin typer app; each command group lives in its own module."""

from __future__ import annotations

import logging
import os
from typing import Any

import typer
from typer.core import TyperGroup

from frame_retrieval.cli import (
    bench_cmd,
    decompose_cmd,
    import_cmd,
    memory_cmd,
    probes_cmd,
    protocol_cmd,
    query_cmd,
    search_cmd,
    serve_cmd,
    world_cmd,
)


class FrameGroup(TyperGroup):
    """The root command group: runs every command with CLI-worded error fixes (:mod:`frame_retrieval._wording`),
    with progress silenced under ``--quiet``, and turns a missing optional package into one ``Error:`` message
    with the pip lines (exit code 1, no traceback)."""

    def invoke(self, ctx: Any) -> Any:  # a click Context
        from frame_retrieval._deps import MissingDependencyError
        from frame_retrieval._progress import quiet
        from frame_retrieval._wording import cli_wording

        with cli_wording(), quiet(bool(ctx.params.get("quiet"))):
            try:
                return super().invoke(ctx)
            except MissingDependencyError as exc:
                typer.echo(f"Error: {exc}", err=True)
                raise typer.Exit(1) from None


app = typer.Typer(
    name="frame",
    cls=FrameGroup,
    help="FRAME: factored retrieval via attribute readouts for object-centric scene memory.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain (click-style) help: typer's rich help prints a type such as `<bool>` after every flag, `--help` too.
    rich_markup_mode=None,
)


@app.callback()
def _root(
    quiet: bool = typer.Option(
        False, "--quiet", "-q", help="No progress output (else: a bar on a terminal, plain lines in a log)."
    ),
) -> None:
    """FRAME: factored retrieval via attribute readouts for object-centric scene memory."""


app.add_typer(world_cmd.app, name="world", help="Build the embedded synthetic world.")
app.add_typer(protocol_cmd.app, name="protocol", help="Build and inspect the retrieval protocol.")
app.add_typer(probes_cmd.app, name="probes", help="Train and report attribute probes.")
app.add_typer(import_cmd.app, name="import", help="Import real scene data into scene memories.")
app.add_typer(memory_cmd.app, name="memory", help="Inspect, check, vacuum, export and import scene memories (folder, SQLite, PostgreSQL).")
app.add_typer(bench_cmd.app, name="bench", help="Run the paper's evaluation end to end.")
decompose_cmd.register(app)
query_cmd.register(app)
search_cmd.register(app)
serve_cmd.register(app)


def main() -> None:
    """Entry point of the ``frame`` console script."""
    logging.basicConfig(level=os.environ.get("FRAME_LOG_LEVEL", "WARNING"), format="%(levelname)s %(name)s: %(message)s")
    app()


if __name__ == "__main__":
    main()

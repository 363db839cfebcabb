"""`frame decompose` command."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the `decompose` command to the top-level app."""

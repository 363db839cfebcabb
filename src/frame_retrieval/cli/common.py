"""Helpers shared by CLI commands: error reporting and JSON printing."""

from __future__ import annotations

import json
import math
import sys
from typing import Any, NoReturn

import typer


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``Error: message`` to stderr and exit with ``code``."""
    typer.echo(f"Error: {message}", err=True)
    raise typer.Exit(code)


#: Significant digits of the floats that ``--json`` prints (float32 holds about 7; binary noise such as
#: ``39.800000000000004`` goes). Result files keep full precision.
JSON_SIGNIFICANT_DIGITS = 7


def round_floats(obj: Any, digits: int = JSON_SIGNIFICANT_DIGITS) -> Any:
    """A copy of ``obj`` (dicts, lists, tuples as lists) with every finite float rounded to ``digits`` significant
    digits; ints, bools, strings, None and non-finite floats are kept as they are."""
    if isinstance(obj, float) and not isinstance(obj, bool):
        return float(f"{obj:.{digits}g}") if math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [round_floats(v, digits) for v in obj]
    return obj


def print_json(obj: Any) -> None:
    """Print one JSON object on one line to stdout, floats rounded to :data:`JSON_SIGNIFICANT_DIGITS` significant
    digits (:func:`round_floats`)."""
    sys.stdout.write(json.dumps(round_floats(obj), sort_keys=False) + "\n")


def progress_enabled() -> bool:
    """Whether commands report progress: always, except under ``frame --quiet`` or ``FRAME_PROGRESS=off``; the
    report is a bar on a terminal and plain lines in a log (:mod:`frame_retrieval._progress`)."""
    from frame_retrieval._progress import progress_mode

    return progress_mode(True) != "off"

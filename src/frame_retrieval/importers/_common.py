"""Small helpers shared by the importers of other people's formats (ConceptGraphs JSON, Spark-DSG, HSSD-hab)."""

from __future__ import annotations

import re
from pathlib import Path

from frame_retrieval.importers.plain_json import _SCENE_ID_RE

_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-]+")
_SUFFIXES = (".pkl.gz", ".json.gz", ".json", ".pkl", ".gz")


def default_scene_id(path: str | Path, fallback: str = "scene") -> str:
    """A safe scene id from a file name: the name without its suffixes, other characters replaced by ``_``.

    ``obj_json_r_mapping.json`` -> ``obj_json_r_mapping``; ``my map (1).json`` -> ``my_map_1``.
    """
    name = Path(path).name
    for suffix in _SUFFIXES:
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
            break
    sid = _UNSAFE.sub("_", name).strip("_.-")
    return sid if sid and _SCENE_ID_RE.match(sid) else fallback


def check_scene_id(scene_id: str, option: str = "--scene-id") -> str:
    """``scene_id`` when it is a safe file name, else a ValueError naming the option and the rule."""
    if not isinstance(scene_id, str) or not _SCENE_ID_RE.match(scene_id):
        raise ValueError(
            f"{option} {scene_id!r} is not a safe scene id; use letters, digits, '_', '-' and '.' only "
            "(not starting with '.' or '-'), e.g. apartment_1."
        )
    return scene_id


def is_number(x: object) -> bool:
    """A JSON number (bools excluded)."""
    return isinstance(x, int | float) and not isinstance(x, bool)


def shown_number(x: int | float) -> str:
    """A number for a message: its repr, but a long integer (``10**400``) as ``a 401-digit integer``."""
    text = repr(x)
    return f"a {len(str(abs(x)))}-digit integer" if isinstance(x, int) and len(text) > 24 else text


__all__ = ["check_scene_id", "default_scene_id", "is_number", "shown_number"]

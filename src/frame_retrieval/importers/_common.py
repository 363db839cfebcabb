"""Small helpers shared by the importers of other people's formats (ConceptGraphs JSON, Spark-DSG, HSSD-hab)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from frame_retrieval.importers.plain_json import _SCENE_ID_RE, derive_labels
from frame_retrieval.memory.model import ObjectNode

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


def detection_node(
    scene_id: str,
    object_id: str,
    category: str,
    center: tuple[float, float, float],
    size: tuple[float, float, float],
    caption: str,
    short_caption: str,
    extra: dict[str, Any],
) -> ObjectNode:
    """The node of a detected object (a mapping system's tag, box and caption; no asset, materials unknown): labels
    from the category and size (:func:`~frame_retrieval.importers.plain_json.derive_labels`), never from captions."""
    return ObjectNode(
        object_id=object_id,
        asset_id=f"{scene_id}:{object_id}",
        category=category,
        labels=derive_labels(category, size, None, None, asset_id=object_id),
        center=center,
        size=size,
        caption=caption,
        short_caption=short_caption,
        extra=extra,
    )

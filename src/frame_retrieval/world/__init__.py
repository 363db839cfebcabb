"""The embedded synthetic world: a built-in, offline stand-in for HSSD with simulated perception.

- :func:`build_world` (``frame world build``): asset catalogue, houses with rooms, placed objects and edges,
  six-field captions, text embeddings (the bundled MiniLM on the captions), simulated visual embeddings and a
  matching text tower; written as a memory root plus ``world.json``, ``assets.json`` and the tower file.
- :func:`load_visual_text_tower`: texts into the simulated visual space (zero-shot text-image methods).

Attribute labels come from :mod:`frame_retrieval.attributes`, never from the generator. Everything the world
produces carries ``synthetic: true``, the world name, seed and generator version. See docs/world.md.
"""

from __future__ import annotations

from frame_retrieval.world.build import (
    GENERATOR_VERSION,
    N_HOUSES,
    WORLD_NAME,
    WorldError,
    asset_labels,
    build_world,
    is_world,
    load_visual_text_tower,
    read_world_meta,
)
from frame_retrieval.world.perception import PerceptionConfig, VisualTextTower

__all__ = [
    "GENERATOR_VERSION",
    "N_HOUSES",
    "WORLD_NAME",
    "PerceptionConfig",
    "VisualTextTower",
    "WorldError",
    "asset_labels",
    "build_world",
    "is_world",
    "load_visual_text_tower",
    "read_world_meta",
]

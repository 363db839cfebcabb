"""Scene memory: data model (:mod:`.model`) and on-disk store (:mod:`.store`, format in docs/formats.md)."""

from __future__ import annotations

from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.memory.store import (
    MemoryFormatError,
    MemoryStore,
    load_scene,
    save_scene,
    scene_content_hash,
)

__all__ = [
    "Edge",
    "MemoryFormatError",
    "MemoryStore",
    "ObjectNode",
    "Room",
    "Scene",
    "load_scene",
    "save_scene",
    "scene_content_hash",
]

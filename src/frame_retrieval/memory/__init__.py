"""Scene memory: data model (:mod:`.model`) and on-disk store (:mod:`.store`)."""

from __future__ import annotations

from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene

__all__ = ["Edge", "ObjectNode", "Room", "Scene"]

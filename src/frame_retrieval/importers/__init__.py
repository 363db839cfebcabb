"""Importers: turn real scene data into scene memories (one :class:`~frame_retrieval.memory.Scene` per house)."""

from __future__ import annotations

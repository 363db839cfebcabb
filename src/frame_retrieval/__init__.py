"""frame-retrieval: FRAME (Factored Retrieval via Attribute Readouts) for object-centric scene memory."""

from __future__ import annotations

__version__ = "0.1.0"

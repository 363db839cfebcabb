"""Where the tests find the real data of ``../shared/data`` (read in place, never copied into the repository).

Order: ``$FRAME_SHARED_DATA``, then ``<repo>/../shared/data`` (the layout of every checkout and CI run), then
``/work/shared/data``. Tests that need a dataset skip cleanly when none of them holds it.
"""

from __future__ import annotations

import os
from pathlib import Path


def _find() -> Path:
    candidates = []
    if os.environ.get("FRAME_SHARED_DATA"):
        candidates.append(Path(os.environ["FRAME_SHARED_DATA"]))
    candidates += [Path(__file__).resolve().parents[2] / "shared" / "data", Path("/work/shared/data")]
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[0]


SHARED_DATA: Path = _find()

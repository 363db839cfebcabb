"""size_* labels from an asset's dimensions ``(width, depth, height)`` in metres (height vertical).

The paper does not print its size thresholds; these are ours (rationale and measured shares in
docs/attributes.md, "Sizes"). Horizontal axes are not trusted to be ordered (HSSD ``size_xyz`` is in scene axes,
ProcTHOR boxes in asset axes), so "width" below is the LARGER horizontal extent ``max(width, depth)``.

- small / medium / large partition every object by its largest extent ``L = max(width, depth, height)``:
  small ``L < SMALL_MAX_EXTENT``, medium ``SMALL_MAX_EXTENT <= L < LARGE_MIN_EXTENT``, large ``L >= LARGE_MIN_EXTENT``.
  The largest extent (not volume) is used because flat objects (carpets, pictures, curtains) look as big as
  their longest side; their volume is tiny.
- tall: ``height >= TALL_MIN_HEIGHT`` and ``height > TALL_MIN_ASPECT * width``.
- low: ``height < LOW_MAX_HEIGHT`` and ``height <= LOW_MAX_ASPECT * width`` (low-slung, not merely small: a mug
  is small, not low).
- wide: ``width >= WIDE_MIN_WIDTH``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

#: small iff the largest extent is below this (m). About a forearm: lamps, vases, small plants, stools' tops.
SMALL_MAX_EXTENT: Final[float] = 0.6
#: large iff the largest extent is at least this (m). Beyond a person's reach: beds, couches, wardrobes, big tables.
LARGE_MIN_EXTENT: Final[float] = 1.5
#: tall needs at least this height (m): clearly above tables (0.75), counters (0.9) and sideboards (~1.0).
TALL_MIN_HEIGHT: Final[float] = 1.4
#: tall also needs height > this * width (taller than wide).
TALL_MIN_ASPECT: Final[float] = 1.0
#: low needs a height below this (m): under seat/knee height (~0.45).
LOW_MAX_HEIGHT: Final[float] = 0.4
#: low also needs height <= this * width (at least twice as wide as tall).
LOW_MAX_ASPECT: Final[float] = 0.5
#: wide needs a larger horizontal extent of at least this (m): a two- or three-seat couch, a dining table.
WIDE_MIN_WIDTH: Final[float] = 1.5

SIZE_KEYS: Final[tuple[str, ...]] = ("size_small", "size_medium", "size_large", "size_tall", "size_low", "size_wide")


def _check_dims(dims: Sequence[float]) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in dims)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"dims must be three numbers (width, depth, height) in metres; got {dims!r}.") from exc
    if len(vals) != 3:
        raise ValueError(f"dims must have 3 entries (width, depth, height) in metres; got {len(vals)}: {dims!r}.")
    if not all(math.isfinite(v) and v >= 0.0 for v in vals):
        raise ValueError(f"dims must be finite and >= 0 (metres); got {dims!r}. Fix or drop the asset's dimensions.")
    if max(vals) <= 0.0:
        raise ValueError(f"dims are all zero ({dims!r}); an object needs a positive extent. Pass dims=None if unknown.")
    return vals[0], vals[1], vals[2]


def size_labels(dims: Sequence[float] | None) -> dict[str, bool]:
    """All six ``size_*`` labels (True/False) from ``(width, depth, height)`` in metres; ``{}`` when dims is None.

    Raises:
        ValueError: dims do not have 3 finite non-negative entries with a positive maximum.
    """
    if dims is None:
        return {}
    width, depth, height = _check_dims(dims)
    horiz = max(width, depth)
    extent = max(horiz, height)
    return {
        "size_small": extent < SMALL_MAX_EXTENT,
        "size_medium": SMALL_MAX_EXTENT <= extent < LARGE_MIN_EXTENT,
        "size_large": extent >= LARGE_MIN_EXTENT,
        "size_tall": height >= TALL_MIN_HEIGHT and height > TALL_MIN_ASPECT * horiz,
        "size_low": height < LOW_MAX_HEIGHT and height <= LOW_MAX_ASPECT * horiz,
        "size_wide": horiz >= WIDE_MIN_WIDTH,
    }

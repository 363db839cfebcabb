"""roughness_matte, roughness_glossy and metallic from PBR values of an asset's material parts.

Surface shares: each part's ``weight`` is its share of the surface; shares are normalised over the parts that
carry the value in question (parts with ``None`` are unknown for it). Rationale in docs/attributes.md, "PBR".

- Roughness ``r`` = surface-weighted mean roughness of the parts that have one. matte iff ``r >= MATTE_MIN_ROUGHNESS``,
  glossy iff ``r <= GLOSSY_MAX_ROUGHNESS``; in the dead zone between them both are False (known to be neither).
  Unknown (keys omitted) when the parts with a roughness cover less than ``MIN_KNOWN_SHARE`` of the surface.
- metallic iff the parts with ``metallic >= METALLIC_MIN_VALUE`` cover at least ``METALLIC_MIN_SHARE`` of the
  surface. False when they cover less and the parts with a known metallic value cover at least
  ``MIN_KNOWN_SHARE``; unknown (omitted) otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from frame_retrieval.attributes.model import MaterialPart

#: glossy iff the surface-weighted roughness is at most this (polished wood, lacquer, glazed ceramic: 0.1-0.35).
GLOSSY_MAX_ROUGHNESS: Final[float] = 0.35
#: matte iff the surface-weighted roughness is at least this (fabric, raw wood, matte paint: 0.7-1.0).
MATTE_MIN_ROUGHNESS: Final[float] = 0.65
#: a part counts as metal when its metallic value is at least this (PBR metallic maps are meant to be 0 or 1).
METALLIC_MIN_VALUE: Final[float] = 0.5
#: metallic iff metal parts cover at least this share of the surface (screws and tiny fittings do not count).
METALLIC_MIN_SHARE: Final[float] = 0.05
#: a value is known for the asset only when parts carrying it cover at least this share of the surface.
MIN_KNOWN_SHARE: Final[float] = 0.5


def pbr_labels(parts: Sequence[MaterialPart]) -> dict[str, bool]:
    """``roughness_matte``, ``roughness_glossy`` and ``metallic`` for the parts that have PBR values.

    Keys whose value is unknown are omitted (``{}`` for parts without any PBR value).
    """
    total = sum(p.weight for p in parts)
    if total <= 0.0:
        return {}
    out: dict[str, bool] = {}
    rough = [p for p in parts if p.roughness is not None and p.weight > 0.0]
    rough_w = sum(p.weight for p in rough)
    if rough and rough_w / total >= MIN_KNOWN_SHARE:
        r = sum(p.weight * float(p.roughness) for p in rough if p.roughness is not None) / rough_w
        out["roughness_matte"] = r >= MATTE_MIN_ROUGHNESS
        out["roughness_glossy"] = r <= GLOSSY_MAX_ROUGHNESS
    met = [p for p in parts if p.metallic is not None and p.weight > 0.0]
    metal_share = sum(p.weight for p in met if p.metallic is not None and p.metallic >= METALLIC_MIN_VALUE) / total
    if metal_share >= METALLIC_MIN_SHARE:
        out["metallic"] = True
    elif met and sum(p.weight for p in met) / total >= MIN_KNOWN_SHARE:
        out["metallic"] = False
    return out

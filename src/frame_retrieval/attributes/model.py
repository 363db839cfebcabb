"""Asset metadata as the attribute rules read it: :class:`AssetMeta` and its :class:`MaterialPart` s."""

from __future__ import annotations

import math
from dataclasses import dataclass

from frame_retrieval.attributes.sizes import _check_dims


def _unit(name: str, value: float | None, owner: str) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{owner}: {name} must be a number in [0, 1] or None; got {value!r}.") from exc
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"{owner}: {name} must be in [0, 1] (PBR convention) or None; got {value!r}.")
    return v


@dataclass(frozen=True)
class MaterialPart:
    """One material part of an asset.

    Attributes:
        name: the material / shader name (e.g. ``"RoboTHOR_Sofa_Alrid_Fabric_Mat"``); may be ``""`` if unnamed.
        roughness: PBR roughness in [0, 1], None when unknown.
        metallic: PBR metallic in [0, 1], None when unknown.
        weight: the part's share of the asset's surface (any non-negative scale; shares are normalised).
    """

    name: str
    roughness: float | None = None
    metallic: float | None = None
    weight: float = 1.0

    def __post_init__(self) -> None:
        owner = f"MaterialPart({self.name!r})"
        if not isinstance(self.name, str):
            raise TypeError(f"{owner}: name must be a str; got {type(self.name).__name__}.")
        object.__setattr__(self, "roughness", _unit("roughness", self.roughness, owner))
        object.__setattr__(self, "metallic", _unit("metallic", self.metallic, owner))
        w = float(self.weight)
        if not (math.isfinite(w) and w >= 0.0):
            raise ValueError(f"{owner}: weight (surface share) must be finite and >= 0; got {self.weight!r}.")
        object.__setattr__(self, "weight", w)


@dataclass(frozen=True)
class AssetMeta:
    """What one asset's metadata says, from any source (HSSD, ProcTHOR, the embedded world, own JSON).

    Attributes:
        asset_id: the source's asset id.
        category: the raw category label (HSSD ``main_category``, ProcTHOR ``objectType``, ...).
        dims: ``(width, depth, height)`` in metres, height vertical; None when unknown.
        materials: the asset's material parts (all of them, when the source lists all).
        articulatable: has movable parts (doors, drawers, lids); None when unknown.
        super_category: the source's own raw super label, if it has one (e.g. HSSD ``super_category``).
    """

    asset_id: str
    category: str
    dims: tuple[float, float, float] | None
    materials: tuple[MaterialPart, ...] = ()
    articulatable: bool | None = None
    super_category: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.asset_id, str) or not self.asset_id:
            raise ValueError(f"AssetMeta: asset_id must be a non-empty str; got {self.asset_id!r}.")
        if not isinstance(self.category, str):
            raise TypeError(f"AssetMeta({self.asset_id!r}): category must be a str; got {self.category!r}.")
        if self.dims is not None:
            object.__setattr__(self, "dims", _check_dims(self.dims))
        parts = tuple(self.materials)
        for p in parts:
            if not isinstance(p, MaterialPart):
                raise TypeError(
                    f"AssetMeta({self.asset_id!r}): materials must be MaterialPart objects; got {type(p).__name__}. "
                    "Wrap names as MaterialPart(name)."
                )
        object.__setattr__(self, "materials", parts)
        if self.articulatable is not None and not isinstance(self.articulatable, bool):
            raise TypeError(
                f"AssetMeta({self.asset_id!r}): articulatable must be True, False or None; got {self.articulatable!r}."
            )

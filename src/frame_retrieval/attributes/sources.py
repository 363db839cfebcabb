"""Readers that turn one record of a real source into an :class:`AssetMeta` (ProcTHOR asset, HSSD detection).

They only translate fields; every rule lives in the other modules of this package.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from frame_retrieval.attributes.labels import label_asset
from frame_retrieval.attributes.materials import material_from_product_name
from frame_retrieval.attributes.model import AssetMeta, MaterialPart

#: ProcTHOR ``secondaryProperties`` value that marks movable parts (doors, drawers, lids).
PROCTHOR_ARTICULATED_PROPERTY = "CanOpen"


def procthor_asset_meta(entry: Mapping[str, Any]) -> AssetMeta:
    """One entry of ProcTHOR's ``asset-database.json`` -> AssetMeta.

    ``boundingBox`` is Unity's (x, y, z) with y up, so dims = (x, z, y). ``materials`` is a list of
    ``[group, material name]`` pairs; each distinct name becomes one part of equal weight (ProcTHOR gives no
    surface shares and no PBR values). articulatable = ``"CanOpen" in secondaryProperties`` when that list exists.
    """
    try:
        asset_id = str(entry["assetId"])
        category = str(entry["objectType"])
    except KeyError as exc:
        raise ValueError(f"ProcTHOR asset entry lacks {exc.args[0]!r}; it needs 'assetId' and 'objectType'.") from exc
    bb = entry.get("boundingBox")
    dims = (float(bb["x"]), float(bb["z"]), float(bb["y"])) if bb else None
    names: list[str] = []
    for pair in entry.get("materials") or []:
        name = str(pair[-1])
        if name not in names:
            names.append(name)
    props = entry.get("secondaryProperties")
    articulatable = None if props is None else PROCTHOR_ARTICULATED_PROPERTY in props
    return AssetMeta(
        asset_id=asset_id,
        category=category,
        dims=dims,
        materials=tuple(MaterialPart(n) for n in names),
        articulatable=articulatable,
    )


def hssd_asset_id(detection: Mapping[str, Any]) -> str:
    """The asset key of an hssd-mini detection: the part of ``id`` before ``'@'``."""
    return str(detection["id"]).split("@", 1)[0]


def hssd_product_name(detection: Mapping[str, Any]) -> str | None:
    """The product name of an hssd-mini detection (second entry of ``labels``), or None."""
    labels = detection.get("labels") or []
    return str(labels[1]) if len(labels) > 1 and labels[1] else None


def hssd_detection_meta(detection: Mapping[str, Any]) -> AssetMeta:
    """One hssd-mini detection -> AssetMeta: category = ``label``, dims = ``size_xyz`` (z up, so (x, y, z))."""
    size = detection.get("size_xyz")
    dims = (float(size[0]), float(size[1]), float(size[2])) if size else None
    return AssetMeta(asset_id=hssd_asset_id(detection), category=str(detection["label"]), dims=dims)


def label_hssd_detection(detection: Mapping[str, Any]) -> dict[str, bool]:
    """All known labels of an hssd-mini detection: categories and sizes from the metadata, materials (three-valued)
    from the product name only (never from captions)."""
    labels = label_asset(hssd_detection_meta(detection))
    product = hssd_product_name(detection)
    if product:
        labels.update(material_from_product_name(product))
    return labels

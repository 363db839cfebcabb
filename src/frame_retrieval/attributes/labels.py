"""``label_asset``: every attribute whose value the metadata determines (the one entry point for all sources)."""

from __future__ import annotations

import logging

from frame_retrieval.attributes.categories import SUPER_SYNONYMS, fine_category, normalize_label, super_category
from frame_retrieval.attributes.materials import classify_material_name
from frame_retrieval.attributes.model import AssetMeta
from frame_retrieval.attributes.pbr import pbr_labels
from frame_retrieval.attributes.sizes import size_labels
from frame_retrieval.vocab import FINE_CATEGORIES, MATERIALS, SUPER_CATEGORIES

logger = logging.getLogger(__name__)


def asset_super_category(meta: AssetMeta, fine: str | None) -> str | None:
    """The super category: from the fine category if in vocabulary, else the source's own super label, else the
    out-of-vocabulary table (``OOV_SUPER_CATEGORIES``) for the category label."""
    if fine is not None:
        return super_category(meta.category, fine)
    if meta.super_category:
        sup = SUPER_SYNONYMS.get(normalize_label(meta.super_category))
        if sup is not None:
            return sup
    return super_category(meta.category)


def material_part_labels(meta: AssetMeta) -> dict[str, bool]:
    """``mat_*`` from the asset's part names: positives for every material named; all 7 known (closed world) only
    when every part with a surface share has a recognised name; ``{}`` without named parts."""
    parts = [p for p in meta.materials if p.weight > 0.0]
    if not parts:
        return {}
    matches = [classify_material_name(p.name, "shader") for p in parts]
    found = set().union(*(m.vocab for m in matches))
    if all(m.recognised for m in matches):
        return {m: m in found for m in MATERIALS}
    return {m: True for m in MATERIALS if m in found}


def label_asset(meta: AssetMeta) -> dict[str, bool]:
    """Every attribute of the 47 whose value the metadata determines; unknown ones are omitted.

    - categories: always known (an asset has one category): the 19 ``cat_*`` (all False when out of vocabulary)
      and the 11 ``super_*`` (all False when it has none);
    - ``size_*``: all six when ``dims`` is known;
    - ``mat_*``: see :func:`material_part_labels`;
    - roughness / metallic: :func:`pbr_labels`;
    - ``articulatable``: the flag when not None.

    Returns:
        attribute name -> True/False, a subset of ``vocab.ATTRIBUTES``.
    """
    fine = fine_category(meta.category)
    sup = asset_super_category(meta, fine)
    out: dict[str, bool] = {c: c == fine for c in FINE_CATEGORIES}
    out.update({s: s == sup for s in SUPER_CATEGORIES})
    out.update(size_labels(meta.dims))
    out.update(material_part_labels(meta))
    out.update(pbr_labels(meta.materials))
    if meta.articulatable is not None:
        out["articulatable"] = meta.articulatable
    return out

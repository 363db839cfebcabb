"""Attribute formulation from asset metadata: every labelling rule and threshold, in one place.

Public API (other modules code against these names)::

    AssetMeta, MaterialPart                      # the metadata the rules read
    label_asset(meta) -> dict[str, bool]         # every attribute whose value is known
    fine_category(label), super_category(label, fine=None), CATEGORY_SYNONYMS
    size_labels(dims)                            # six size_* (thresholds: SMALL_MAX_EXTENT, ...)
    material_labels(names)                       # seven mat_* from ALL part names (closed world)
    material_from_product_name(name)             # three-valued mat_* from a product name
    pbr_labels(parts)                            # roughness_matte / roughness_glossy / metallic

Rules, thresholds and the measured coverage on real data are documented in docs/attributes.md.
"""

from __future__ import annotations

from frame_retrieval.attributes.categories import (
    CATEGORY_SYNONYMS,
    OOV_SUPER_CATEGORIES,
    SUPER_SYNONYMS,
    fine_category,
    normalize_label,
    super_category,
)
from frame_retrieval.attributes.labels import asset_super_category, label_asset, material_part_labels
from frame_retrieval.attributes.materials import (
    APPEARANCE_AFTER,
    APPEARANCE_BEFORE,
    EXCLUDED_PHRASES,
    MATERIAL_KEYWORDS,
    OTHER_MATERIAL_KEYWORDS,
    PRODUCT_NAME_EXCLUDED_PHRASES,
    PRODUCT_NAME_IGNORED,
    SHADER_ONLY_OTHER,
    TEXTILE_OBJECT_KEYWORDS,
    WEAK_MATERIAL_KEYWORDS,
    MaterialMatch,
    classify_material_name,
    material_from_product_name,
    material_labels,
    tokenize_name,
)
from frame_retrieval.attributes.model import AssetMeta, MaterialPart
from frame_retrieval.attributes.pbr import (
    GLOSSY_MAX_ROUGHNESS,
    MATTE_MIN_ROUGHNESS,
    METALLIC_MIN_SHARE,
    METALLIC_MIN_VALUE,
    MIN_KNOWN_SHARE,
    pbr_labels,
)
from frame_retrieval.attributes.sizes import (
    LARGE_MIN_EXTENT,
    LOW_MAX_ASPECT,
    LOW_MAX_HEIGHT,
    SIZE_KEYS,
    SMALL_MAX_EXTENT,
    TALL_MIN_ASPECT,
    TALL_MIN_HEIGHT,
    WIDE_MIN_WIDTH,
    size_labels,
)
from frame_retrieval.attributes.sources import (
    hssd_asset_id,
    hssd_detection_meta,
    hssd_product_name,
    label_hssd_detection,
    procthor_asset_meta,
)

__all__ = [
    "APPEARANCE_AFTER",
    "APPEARANCE_BEFORE",
    "CATEGORY_SYNONYMS",
    "EXCLUDED_PHRASES",
    "GLOSSY_MAX_ROUGHNESS",
    "LARGE_MIN_EXTENT",
    "LOW_MAX_ASPECT",
    "LOW_MAX_HEIGHT",
    "MATERIAL_KEYWORDS",
    "MATTE_MIN_ROUGHNESS",
    "METALLIC_MIN_SHARE",
    "METALLIC_MIN_VALUE",
    "MIN_KNOWN_SHARE",
    "OOV_SUPER_CATEGORIES",
    "OTHER_MATERIAL_KEYWORDS",
    "PRODUCT_NAME_EXCLUDED_PHRASES",
    "PRODUCT_NAME_IGNORED",
    "SHADER_ONLY_OTHER",
    "SIZE_KEYS",
    "SMALL_MAX_EXTENT",
    "SUPER_SYNONYMS",
    "TALL_MIN_ASPECT",
    "TALL_MIN_HEIGHT",
    "TEXTILE_OBJECT_KEYWORDS",
    "WEAK_MATERIAL_KEYWORDS",
    "WIDE_MIN_WIDTH",
    "AssetMeta",
    "MaterialMatch",
    "MaterialPart",
    "asset_super_category",
    "classify_material_name",
    "fine_category",
    "hssd_asset_id",
    "hssd_detection_meta",
    "hssd_product_name",
    "label_asset",
    "label_hssd_detection",
    "material_from_product_name",
    "material_labels",
    "material_part_labels",
    "normalize_label",
    "pbr_labels",
    "procthor_asset_meta",
    "size_labels",
    "super_category",
    "tokenize_name",
]

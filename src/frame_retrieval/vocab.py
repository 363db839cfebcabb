"""The FRAME attribute vocabulary and the 60 attribute compositions, as data.

Everything here is taken verbatim from the paper: section "Attribute vocabulary", the per-attribute
AP table (appendix A.4) and the "Active Attribute Compositions" table (appendix C).

The fine -> super category map is not printed in the paper; it follows HSSD's ``super_category``
field and is consistent with the paper's validation positive counts (e.g. ``super_storage_furniture``
249 = cabinet 79 + chest of drawers 63 + shelves 55 + wardrobe 32 + counter 20).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

FINE_CATEGORIES: Final[tuple[str, ...]] = (
    "cat_chair",
    "cat_table",
    "cat_picture",
    "cat_couch",
    "cat_cabinet",
    "cat_ceiling_lamp",
    "cat_chest_of_drawers",
    "cat_mirror",
    "cat_bed",
    "cat_potted_plant",
    "cat_shelves",
    "cat_table_lamp",
    "cat_stool",
    "cat_curtain",
    "cat_counter",
    "cat_wardrobe",
    "cat_floor_lamp",
    "cat_wall_lamp",
    "cat_carpet",
)
SUPER_CATEGORIES: Final[tuple[str, ...]] = (
    "super_storage_furniture",
    "super_seating_furniture",
    "super_decor",
    "super_lighting",
    "super_support_furniture",
    "super_floor_covering",
    "super_sleeping_furniture",
    "super_plant",
    "super_mirror",
    "super_curtain",
    "super_bathroom_fixtures",
)
SIZES: Final[tuple[str, ...]] = (
    "size_small",
    "size_medium",
    "size_large",
    "size_tall",
    "size_low",
    "size_wide",
)
MATERIALS: Final[tuple[str, ...]] = (
    "mat_metal",
    "mat_wood",
    "mat_fabric",
    "mat_mirror",
    "mat_leather",
    "mat_rug",
    "mat_ceramic",
)
ROUGHNESS: Final[tuple[str, ...]] = ("roughness_matte", "roughness_glossy")
METALLICITY: Final[tuple[str, ...]] = ("metallic",)
ARTICULATABILITY: Final[tuple[str, ...]] = ("articulatable",)

Family = Literal[
    "fine_category",
    "super_category",
    "size",
    "material",
    "roughness",
    "metallicity",
    "articulatability",
]

FAMILIES: Final[dict[str, tuple[str, ...]]] = {
    "fine_category": FINE_CATEGORIES,
    "super_category": SUPER_CATEGORIES,
    "size": SIZES,
    "material": MATERIALS,
    "roughness": ROUGHNESS,
    "metallicity": METALLICITY,
    "articulatability": ARTICULATABILITY,
}

#: All 47 attributes, in the paper's order (fine, super, size, material, roughness, metallic, articulatable).
ATTRIBUTES: Final[tuple[str, ...]] = tuple(a for fam in FAMILIES.values() for a in fam)
ATTRIBUTE_INDEX: Final[dict[str, int]] = {a: i for i, a in enumerate(ATTRIBUTES)}
N_ATTRIBUTES: Final[int] = len(ATTRIBUTES)

#: attribute -> family name
FAMILY_OF: Final[dict[str, str]] = {a: fam for fam, attrs in FAMILIES.items() for a in attrs}

#: The paper's summary groups (Table 3 of the paper): Category = fine + super; Other = roughness, metallic, articulatable.
FAMILY_GROUPS: Final[dict[str, tuple[str, ...]]] = {
    "Category": ("fine_category", "super_category"),
    "Size": ("size",),
    "Material": ("material",),
    "Other properties": ("roughness", "metallicity", "articulatability"),
}

#: "Properties" in the paper's sense: everything that is not a category.
PROPERTY_FAMILIES: Final[tuple[str, ...]] = ("size", "material", "roughness", "metallicity", "articulatability")

#: fine category -> super category (HSSD ``super_category``).
FINE_TO_SUPER: Final[dict[str, str]] = {
    "cat_chair": "super_seating_furniture",
    "cat_couch": "super_seating_furniture",
    "cat_stool": "super_seating_furniture",
    "cat_table": "super_support_furniture",
    "cat_cabinet": "super_storage_furniture",
    "cat_chest_of_drawers": "super_storage_furniture",
    "cat_shelves": "super_storage_furniture",
    "cat_wardrobe": "super_storage_furniture",
    "cat_counter": "super_storage_furniture",
    "cat_picture": "super_decor",
    "cat_ceiling_lamp": "super_lighting",
    "cat_table_lamp": "super_lighting",
    "cat_floor_lamp": "super_lighting",
    "cat_wall_lamp": "super_lighting",
    "cat_carpet": "super_floor_covering",
    "cat_bed": "super_sleeping_furniture",
    "cat_potted_plant": "super_plant",
    "cat_mirror": "super_mirror",
    "cat_curtain": "super_curtain",
}

#: Probe inclusion threshold (appendix A.2): an attribute gets a probe only with >= 30 positive training objects.
MIN_POSITIVES: Final[int] = 30

CompositionClass = Literal["C1", "C2", "C3", "C4", "C5", "C6"]

CLASS_NAMES: Final[dict[str, str]] = {
    "C1": "Fine cat.",
    "C2": "Fine cat. + material",
    "C3": "Fine cat. + size",
    "C4": "Fine cat. + other property",
    "C5": "Super cat. + one property",
    "C6": "Three attributes",
}


@dataclass(frozen=True)
class Composition:
    """A target specification: a conjunction of 1-3 attributes (appendix C of the paper).

    Attributes:
        name: the paper's composition name, e.g. ``"fabric_chair"``.
        cls: the composition class, ``"C1"`` .. ``"C6"``.
        attributes: the required attributes, head category (fine or super) first.
        unseen: True for the 17 unseen test-only compositions (daggered in the paper).
    """

    name: str
    cls: str
    attributes: tuple[str, ...]
    unseen: bool

    @property
    def head(self) -> str:
        """The category attribute (fine or super) that fixes the head noun."""
        return self.attributes[0]

    @property
    def properties(self) -> tuple[str, ...]:
        """The non-category attributes."""
        return self.attributes[1:]


def _c(name: str, cls: str, attrs: tuple[str, ...], unseen: bool = False) -> Composition:
    return Composition(name=name, cls=cls, attributes=attrs, unseen=unseen)


_SF = "super_storage_furniture"
_SE = "super_seating_furniture"

#: The 60 active compositions, grouped by class, in the paper's order. ``unseen=True`` marks a dagger.
COMPOSITIONS: Final[tuple[Composition, ...]] = (
    # C1: fine category (8)
    _c("cabinet", "C1", ("cat_cabinet",)),
    _c("carpet", "C1", ("cat_carpet",)),
    _c("ceiling_lamp", "C1", ("cat_ceiling_lamp",), True),
    _c("chair", "C1", ("cat_chair",), True),
    _c("couch", "C1", ("cat_couch",)),
    _c("mirror", "C1", ("cat_mirror",)),
    _c("potted_plant", "C1", ("cat_potted_plant",)),
    _c("table", "C1", ("cat_table",), True),
    # C2: fine category + material (7)
    _c("fabric_chair", "C2", ("cat_chair", "mat_fabric"), True),
    _c("leather_chair", "C2", ("cat_chair", "mat_leather")),
    _c("metal_ceiling_lamp", "C2", ("cat_ceiling_lamp", "mat_metal")),
    _c("metal_chair", "C2", ("cat_chair", "mat_metal")),
    _c("metal_table", "C2", ("cat_table", "mat_metal")),
    _c("wood_shelves", "C2", ("cat_shelves", "mat_wood")),
    _c("wood_table", "C2", ("cat_table", "mat_wood")),
    # C3: fine category + size (12)
    _c("large_cabinet", "C3", ("cat_cabinet", "size_large")),
    _c("large_chair", "C3", ("cat_chair", "size_large")),
    _c("large_potted_plant", "C3", ("cat_potted_plant", "size_large")),
    _c("large_table", "C3", ("cat_table", "size_large")),
    _c("medium_carpet", "C3", ("cat_carpet", "size_medium")),
    _c("medium_ceiling_lamp", "C3", ("cat_ceiling_lamp", "size_medium"), True),
    _c("medium_picture", "C3", ("cat_picture", "size_medium")),
    _c("medium_potted_plant", "C3", ("cat_potted_plant", "size_medium")),
    _c("medium_table", "C3", ("cat_table", "size_medium")),
    _c("tall_cabinet", "C3", ("cat_cabinet", "size_tall")),
    _c("tall_potted_plant", "C3", ("cat_potted_plant", "size_tall")),
    _c("wide_table", "C3", ("cat_table", "size_wide")),
    # C4: fine category + other property (4)
    _c("glossy_table", "C4", ("cat_table", "roughness_glossy"), True),
    _c("matte_table", "C4", ("cat_table", "roughness_matte")),
    _c("metallic_cabinet", "C4", ("cat_cabinet", "metallic")),
    _c("metallic_ceiling_lamp", "C4", ("cat_ceiling_lamp", "metallic")),
    # C5: super category + one property (19)
    _c("ceramic_bathroom_fixtures", "C5", ("super_bathroom_fixtures", "mat_ceramic")),
    _c("fabric_seating_furniture", "C5", (_SE, "mat_fabric")),
    _c("glossy_storage_furniture", "C5", (_SF, "roughness_glossy"), True),
    _c("large_plant", "C5", ("super_plant", "size_large")),
    _c("large_seating_furniture", "C5", (_SE, "size_large")),
    _c("large_storage_furniture", "C5", (_SF, "size_large"), True),
    _c("matte_storage_furniture", "C5", (_SF, "roughness_matte")),
    _c("medium_plant", "C5", ("super_plant", "size_medium")),
    _c("medium_seating_furniture", "C5", (_SE, "size_medium")),
    _c("medium_storage_furniture", "C5", (_SF, "size_medium"), True),
    _c("metal_bathroom_fixtures", "C5", ("super_bathroom_fixtures", "mat_metal")),
    _c("metal_seating_furniture", "C5", (_SE, "mat_metal")),
    _c("metal_storage_furniture", "C5", (_SF, "mat_metal"), True),
    _c("tall_plant", "C5", ("super_plant", "size_tall")),
    _c("tall_storage_furniture", "C5", (_SF, "size_tall"), True),
    _c("wide_seating_furniture", "C5", (_SE, "size_wide")),
    _c("wide_storage_furniture", "C5", (_SF, "size_wide"), True),
    _c("wood_seating_furniture", "C5", (_SE, "mat_wood")),
    _c("wood_storage_furniture", "C5", (_SF, "mat_wood"), True),
    # C6: three attributes (10)
    _c("large_glossy_storage_furniture", "C6", (_SF, "size_large", "roughness_glossy")),
    _c("large_metal_storage_furniture", "C6", (_SF, "size_large", "mat_metal"), True),
    _c("medium_fabric_seating_furniture", "C6", (_SE, "size_medium", "mat_fabric")),
    _c("medium_glossy_storage_furniture", "C6", (_SF, "size_medium", "roughness_glossy"), True),
    _c("medium_metal_storage_furniture", "C6", (_SF, "size_medium", "mat_metal")),
    _c("medium_wood_storage_furniture", "C6", (_SF, "size_medium", "mat_wood")),
    _c("tall_glossy_storage_furniture", "C6", (_SF, "size_tall", "roughness_glossy")),
    _c("tall_metal_storage_furniture", "C6", (_SF, "size_tall", "mat_metal"), True),
    _c("wide_metal_storage_furniture", "C6", (_SF, "size_wide", "mat_metal")),
    _c("wide_wood_storage_furniture", "C6", (_SF, "size_wide", "mat_wood"), True),
)
COMPOSITION_BY_NAME: Final[dict[str, Composition]] = {c.name: c for c in COMPOSITIONS}

#: The paper's table 1 (pairs per class; targets and near-misses per scene), for side-by-side reports.
PAPER_TABLE1: Final[dict[str, dict[str, float | None]]] = {
    "C1": {"val_pairs": 1190, "test_pairs": 750, "targets_per_scene": 4.60, "near_misses_per_scene": None},
    "C2": {"val_pairs": 1030, "test_pairs": 160, "targets_per_scene": 2.03, "near_misses_per_scene": 18.65},
    "C3": {"val_pairs": 2260, "test_pairs": 190, "targets_per_scene": 2.52, "near_misses_per_scene": 33.29},
    "C4": {"val_pairs": 530, "test_pairs": 200, "targets_per_scene": 2.60, "near_misses_per_scene": 49.53},
    "C5": {"val_pairs": 2500, "test_pairs": 1690, "targets_per_scene": 3.84, "near_misses_per_scene": 27.59},
    "C6": {"val_pairs": 1000, "test_pairs": 730, "targets_per_scene": 2.40, "near_misses_per_scene": 11.25},
    "Total": {"val_pairs": 8510, "test_pairs": 3720, "targets_per_scene": None, "near_misses_per_scene": None},
}

#: The paper's table 2 (scene-level statistics per split).
PAPER_TABLE2: Final[dict[str, dict[str, float]]] = {
    "Scenes": {"train": 117, "val": 25, "test": 26},
    "Objects / scene": {"train": 109.9, "val": 105.2, "test": 118.5},
    "Rooms / scene": {"train": 5.32, "val": 5.20, "test": 5.15},
}

#: The paper's probe validation AP per attribute (appendix table), (AP_vis, AP_vt, N+_val).
PAPER_PROBE_AP: Final[dict[str, tuple[float, float, int]]] = {
    "cat_bed": (1.000, 1.000, 54),
    "cat_couch": (0.993, 0.995, 53),
    "cat_chair": (0.991, 0.993, 102),
    "cat_potted_plant": (0.993, 0.990, 46),
    "cat_picture": (0.979, 0.977, 172),
    "cat_ceiling_lamp": (0.979, 0.971, 77),
    "cat_carpet": (0.949, 0.953, 122),
    "cat_curtain": (0.946, 0.947, 39),
    "cat_table_lamp": (0.953, 0.945, 43),
    "cat_floor_lamp": (0.910, 0.931, 34),
    "cat_table": (0.909, 0.925, 120),
    "cat_mirror": (0.899, 0.900, 50),
    "cat_stool": (0.822, 0.895, 13),
    "cat_chest_of_drawers": (0.897, 0.860, 63),
    "cat_wardrobe": (0.834, 0.854, 32),
    "cat_cabinet": (0.790, 0.805, 79),
    "cat_shelves": (0.736, 0.748, 55),
    "cat_wall_lamp": (0.733, 0.700, 16),
    "cat_counter": (0.468, 0.501, 20),
    "super_sleeping_furniture": (1.000, 1.000, 54),
    "super_seating_furniture": (0.991, 0.991, 183),
    "super_plant": (0.996, 0.988, 47),
    "super_decor": (0.980, 0.977, 172),
    "super_lighting": (0.980, 0.977, 171),
    "super_floor_covering": (0.951, 0.956, 122),
    "super_curtain": (0.946, 0.948, 39),
    "super_bathroom_fixtures": (0.940, 0.920, 39),
    "super_storage_furniture": (0.913, 0.912, 249),
    "super_support_furniture": (0.902, 0.901, 135),
    "super_mirror": (0.902, 0.896, 50),
    "mat_metal": (0.612, 0.581, 433),
    "mat_mirror": (0.620, 0.568, 53),
    "mat_wood": (0.583, 0.546, 262),
    "mat_rug": (0.489, 0.407, 50),
    "mat_ceramic": (0.493, 0.394, 30),
    "mat_leather": (0.378, 0.387, 52),
    "mat_fabric": (0.361, 0.373, 136),
    "size_large": (0.926, 0.915, 541),
    "size_low": (0.904, 0.893, 177),
    "size_wide": (0.898, 0.884, 437),
    "size_small": (0.870, 0.861, 529),
    "size_tall": (0.868, 0.853, 297),
    "size_medium": (0.795, 0.774, 649),
    "roughness_matte": (0.816, 0.784, 577),
    "roughness_glossy": (0.652, 0.621, 346),
    "metallic": (0.944, 0.930, 1177),
    "articulatable": (0.949, 0.950, 287),
}

#: The paper's family summary (table "Probe validation AP"): group -> (AP_vis, AP_vt).
PAPER_PROBE_FAMILY_AP: Final[dict[str, tuple[float, float]]] = {
    "Category": (0.909, 0.912),
    "Size": (0.877, 0.863),
    "Material": (0.505, 0.465),
    "Other properties": (0.840, 0.821),
}

#: The paper's main test table (P@1, Hit@5, MRR, mAP in percent; median latency in ms).
PAPER_MAIN_TABLE: Final[dict[str, dict[str, float]]] = {
    "zs-visual": {"P@1": 46.40, "Hit@5": 83.92, "MRR": 62.22, "mAP": 51.57, "latency_ms": 10},
    "zs-caption": {"P@1": 30.16, "Hit@5": 72.58, "MRR": 48.33, "mAP": 37.79, "latency_ms": 13},
    "zs-vc": {"P@1": 46.77, "Hit@5": 82.66, "MRR": 61.60, "mAP": 49.19, "latency_ms": 24},
    "biencoder": {"P@1": 48.87, "Hit@5": 87.15, "MRR": 65.13, "mAP": 54.44, "latency_ms": 14},
    "crossencoder": {"P@1": 62.58, "Hit@5": 93.79, "MRR": 75.50, "mAP": 66.06, "latency_ms": 10},
    "cg-llm": {"P@1": 27.23, "Hit@5": 66.53, "MRR": 43.96, "mAP": 29.66, "latency_ms": 1996},
    "bbq": {"P@1": 41.21, "Hit@5": 75.13, "MRR": 55.17, "mAP": 38.11, "latency_ms": 6256},
    "embodiedrag": {"P@1": 44.57, "Hit@5": 78.68, "MRR": 59.10, "mAP": 48.20, "latency_ms": 3187},
    "hovsg": {"P@1": 42.02, "Hit@5": 77.88, "MRR": 57.50, "mAP": 45.64, "latency_ms": 4398},
    "frame-zs": {"P@1": 35.67, "Hit@5": 68.20, "MRR": 50.53, "mAP": 40.65, "latency_ms": 1532},
    "frame-vis": {"P@1": 77.82, "Hit@5": 96.21, "MRR": 86.01, "mAP": 78.30, "latency_ms": 1638},
    "frame-vt": {"P@1": 75.75, "Hit@5": 95.97, "MRR": 84.62, "mAP": 76.28, "latency_ms": 1750},
}

#: The paper's per-class test P@1 (appendix table).
PAPER_PER_CLASS_P1: Final[dict[str, dict[str, float]]] = {
    "zs-visual": {"C1": 78.53, "C2": 59.38, "C3": 65.26, "C4": 38.00, "C5": 39.35, "C6": 24.25},
    "zs-caption": {"C1": 48.27, "C2": 25.62, "C3": 23.68, "C4": 15.00, "C5": 31.30, "C6": 15.75},
    "zs-vc": {"C1": 81.20, "C2": 48.12, "C3": 66.32, "C4": 32.50, "C5": 40.71, "C6": 23.97},
    "biencoder": {"C1": 88.53, "C2": 35.62, "C3": 68.42, "C4": 13.00, "C5": 42.84, "C6": 29.73},
    "crossencoder": {"C1": 95.47, "C2": 50.62, "C3": 60.00, "C4": 44.00, "C5": 62.01, "C6": 38.49},
    "cg-llm": {"C1": 37.73, "C2": 30.00, "C3": 43.16, "C4": 6.00, "C5": 27.93, "C6": 15.89},
    "bbq": {"C1": 68.93, "C2": 41.25, "C3": 77.89, "C4": 4.50, "C5": 38.82, "C6": 18.77},
    "embodiedrag": {"C1": 87.07, "C2": 53.12, "C3": 72.63, "C4": 11.50, "C5": 38.11, "C6": 15.75},
    "hovsg": {"C1": 84.40, "C2": 48.75, "C3": 53.68, "C4": 6.50, "C5": 36.45, "C6": 16.58},
    "frame-zs": {"C1": 87.33, "C2": 37.50, "C3": 48.95, "C4": 2.00, "C5": 29.41, "C6": 2.47},
    "frame-vis": {"C1": 98.67, "C2": 75.00, "C3": 73.68, "C4": 53.50, "C5": 79.64, "C6": 60.55},
    "frame-vt": {"C1": 97.73, "C2": 62.50, "C3": 73.68, "C4": 53.00, "C5": 78.34, "C6": 56.85},
}


def family_group_of(attribute: str) -> str:
    """The paper's summary group ("Category", "Size", "Material", "Other properties") of an attribute."""
    fam = FAMILY_OF[attribute]
    for group, fams in FAMILY_GROUPS.items():
        if fam in fams:
            return group
    raise KeyError(attribute)  # unreachable: every family is in a group


def check_attribute(name: str) -> str:
    """Return ``name`` if it is a vocabulary attribute, else raise a ValueError that suggests close names."""
    if name in ATTRIBUTE_INDEX:
        return name
    import difflib

    close = difflib.get_close_matches(name, ATTRIBUTES, n=3)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise ValueError(f"Unknown attribute {name!r}.{hint} The vocabulary has {N_ATTRIBUTES} attributes (see frame_retrieval.vocab).")


NounKind = Literal["count", "mass", "plural"]


@dataclass(frozen=True)
class HeadNoun:
    """The fixed head noun of a category attribute.

    Attributes:
        text: the noun phrase, used verbatim in every request.
        kind: ``"count"`` (a chair), ``"mass"`` (a piece of storage furniture) or ``"plural"`` (some shelves).
    """

    text: str
    kind: NounKind = "count"


#: category attribute -> its head noun (the plain name of the category, used by the protocol's requests and by
#: FRAME-ZS's prompts). Super categories use HSSD's super-category noun.
HEAD_NOUNS: Final[dict[str, HeadNoun]] = {
    "cat_chair": HeadNoun("chair"),
    "cat_table": HeadNoun("table"),
    "cat_picture": HeadNoun("picture"),
    "cat_couch": HeadNoun("couch"),
    "cat_cabinet": HeadNoun("cabinet"),
    "cat_ceiling_lamp": HeadNoun("ceiling lamp"),
    "cat_chest_of_drawers": HeadNoun("chest of drawers"),
    "cat_mirror": HeadNoun("mirror"),
    "cat_bed": HeadNoun("bed"),
    "cat_potted_plant": HeadNoun("potted plant"),
    "cat_shelves": HeadNoun("shelves", "plural"),
    "cat_table_lamp": HeadNoun("table lamp"),
    "cat_stool": HeadNoun("stool"),
    "cat_curtain": HeadNoun("curtain"),
    "cat_counter": HeadNoun("counter"),
    "cat_wardrobe": HeadNoun("wardrobe"),
    "cat_floor_lamp": HeadNoun("floor lamp"),
    "cat_wall_lamp": HeadNoun("wall lamp"),
    "cat_carpet": HeadNoun("carpet"),
    "super_storage_furniture": HeadNoun("storage furniture", "mass"),
    "super_seating_furniture": HeadNoun("seating furniture", "mass"),
    "super_decor": HeadNoun("decor", "mass"),
    "super_lighting": HeadNoun("lighting fixture"),
    "super_support_furniture": HeadNoun("support furniture", "mass"),
    "super_floor_covering": HeadNoun("floor covering"),
    "super_sleeping_furniture": HeadNoun("sleeping furniture", "mass"),
    "super_plant": HeadNoun("plant"),
    "super_mirror": HeadNoun("mirror"),
    "super_curtain": HeadNoun("curtain"),
    "super_bathroom_fixtures": HeadNoun("bathroom fixture"),
}

"""Fine and super category labels from raw category strings (HSSD ``main_category``, ProcTHOR ``objectType``, ...).

Every raw label is first normalised by :func:`normalize_label` (CamelCase split, lower case, spaces/hyphens/slashes
to ``_``), so ``"DiningTable"``, ``"dining table"`` and ``"dining_table"`` are the same key. The tables below are
keyed by that normalised form. Decisions (see docs/attributes.md, "Categories"):

- The 19 HSSD ``main_category`` values of the vocabulary map to themselves.
- ProcTHOR object types map by meaning: ArmChair/Chair/OfficeChair -> chair, Sofa -> couch,
  DiningTable/CoffeeTable/SideTable -> table, Dresser -> chest_of_drawers, ShelvingUnit -> shelves,
  HousePlant -> potted_plant, Painting -> picture, DeskLamp -> table_lamp, CounterTop -> counter,
  Blinds/ShowerCurtain -> curtain (HSSD files blinds under ``curtain``), Footstool -> stool.
- ``Desk`` is NOT a ``cat_table``: HSSD, ProcTHOR and WordNet all keep desk apart from table, and "the table"
  does not pick out a desk in ordinary use. It gets ``super_support_furniture`` without a fine category.
- Raw product names (HSSD labels where HSSD had no category, e.g. ``"Sapporo Shelving"``) are not parsed: they
  stay out of vocabulary (distractors). Only exact normalised labels in the tables are mapped.
"""

from __future__ import annotations

import re
from typing import Final

from frame_retrieval.vocab import FINE_CATEGORIES, FINE_TO_SUPER, SUPER_CATEGORIES

_CAMEL1 = re.compile(r"(?<=[a-z0-9])(?=[A-Z])")
_CAMEL2 = re.compile(r"(?<=[A-Z])(?=[A-Z][a-z])")
_NON_ALNUM = re.compile(r"[^a-z0-9]+")


def normalize_label(label: str) -> str:
    """Normalise a raw category label to the key form of the tables: ``"TVStand"`` -> ``"tv_stand"``.

    CamelCase boundaries become ``_``, everything is lower-cased, and every run of non-alphanumeric characters
    becomes one ``_`` (leading/trailing ones are stripped).
    """
    s = _CAMEL2.sub("_", _CAMEL1.sub("_", label.strip()))
    return _NON_ALNUM.sub("_", s.lower()).strip("_")


def _fine(cat: str, *labels: str) -> dict[str, str]:
    return {normalize_label(lab): cat for lab in labels}


# fmt: off
#: normalised raw label -> fine category. Covers the HSSD ``main_category`` names of the vocabulary, ProcTHOR
#: object types and common English synonyms. Anything not listed is out of vocabulary (``fine_category`` -> None).
CATEGORY_SYNONYMS: Final[dict[str, str]] = {
    # identity: the HSSD main_category values of the vocabulary ("chair", "ceiling_lamp", ...)
    **{c.removeprefix("cat_"): c for c in FINE_CATEGORIES},
    **_fine("cat_chair", "ArmChair", "armchair", "OfficeChair", "office chair", "dining chair", "desk chair",
            "lounge chair", "accent chair", "rocking chair", "chairs"),
    **_fine("cat_table", "DiningTable", "CoffeeTable", "SideTable", "end table", "console table",
            "kitchen table", "tables"),
    **_fine("cat_picture", "Painting", "poster", "wall art", "artwork", "pictures"),
    **_fine("cat_couch", "Sofa", "sofas", "couches", "loveseat", "sectional", "sofa bed"),
    **_fine("cat_cabinet", "cabinets", "cupboard", "sideboard", "bathroom cabinet", "kitchen cabinet"),
    **_fine("cat_ceiling_lamp", "ceiling light", "pendant lamp", "pendant light", "chandelier"),
    **_fine("cat_chest_of_drawers", "Dresser", "dressers", "chest of drawers", "nightstand", "night stand",
            "bedside table"),
    **_fine("cat_mirror", "mirrors", "wall mirror"),
    **_fine("cat_bed", "beds"),
    **_fine("cat_potted_plant", "HousePlant", "house plant", "potted plants"),
    **_fine("cat_shelves", "ShelvingUnit", "shelving unit", "shelf", "shelving", "bookcase", "bookshelf",
            "bookshelves"),
    **_fine("cat_table_lamp", "DeskLamp", "desk lamp", "table lamps"),
    **_fine("cat_stool", "stools", "Footstool", "foot stool", "bar stool"),
    **_fine("cat_curtain", "curtains", "Blinds", "ShowerCurtain", "drapes"),
    **_fine("cat_counter", "CounterTop", "countertop", "counters", "kitchen counter", "kitchen island"),
    **_fine("cat_wardrobe", "wardrobes", "closet", "armoire"),
    **_fine("cat_floor_lamp", "floor lamps", "standing lamp"),
    **_fine("cat_wall_lamp", "wall light", "sconce", "wall sconce"),
    **_fine("cat_carpet", "rug", "rugs", "carpets", "area rug", "runner rug"),
}


def _sup(sup: str, *labels: str) -> dict[str, str]:
    return {normalize_label(lab): sup for lab in labels}


#: normalised OUT-OF-VOCABULARY label -> super category. A vocabulary category always takes its super category
#: from ``vocab.FINE_TO_SUPER``; these are the OOV labels that still belong to a vocabulary super category.
#: Deliberately absent: decor items (vase, candle, statue, picture_frame, clock): the paper's validation counts
#: have super_decor == cat_picture (172 == 172), so OOV decor is not super_decor there.
OOV_SUPER_CATEGORIES: Final[dict[str, str]] = {
    **_sup("super_bathroom_fixtures", "toilet", "sink", "bathtub", "bath", "shower", "ShowerHead",
           "washbasin", "basin", "bidet", "urinal", "Faucet", "tap"),
    **_sup("super_seating_furniture", "bench", "Ottoman", "pouf", "pouffe", "beanbag", "bean bag",
           "sofa chair"),
    **_sup("super_support_furniture", "Desk", "desks", "stand", "TVStand", "tv stand", "tv console"),
    **_sup("super_storage_furniture", "filing_cabinet", "file cabinet", "LaundryHamper"),
    **_sup("super_lighting", "pathway_light", "lamp", "light"),
    **_sup("super_plant", "flower", "flowers", "plant", "plants"),
}

#: normalised raw SUPER label (a source's own super category, e.g. HSSD ``super_category``) -> vocabulary super.
SUPER_SYNONYMS: Final[dict[str, str]] = {
    **{s.removeprefix("super_"): s for s in SUPER_CATEGORIES},
    **_sup("super_storage_furniture", "storage"),
    **_sup("super_seating_furniture", "seating"),
    **_sup("super_support_furniture", "support", "tables"),
    **_sup("super_sleeping_furniture", "sleeping", "beds"),
    **_sup("super_plant", "plants"),
    **_sup("super_mirror", "mirrors"),
    **_sup("super_curtain", "curtains"),
    **_sup("super_bathroom_fixtures", "bathroom_fixture", "bathroom"),
    **_sup("super_floor_covering", "floor_coverings"),
}

# fmt: on


def fine_category(label: str) -> str | None:
    """The vocabulary fine category (``"cat_*"``) of a raw label, or None when it is out of vocabulary.

    >>> fine_category("ArmChair"), fine_category("chest_of_drawers"), fine_category("Desk")
    ('cat_chair', 'cat_chest_of_drawers', None)
    """
    if not isinstance(label, str):
        raise TypeError(f"fine_category expects a str label, got {type(label).__name__} ({label!r}).")
    return CATEGORY_SYNONYMS.get(normalize_label(label))


def super_category(label: str, fine: str | None = None) -> str | None:
    """The vocabulary super category (``"super_*"``) of a raw label, or None.

    ``fine`` (a ``cat_*`` name, e.g. from :func:`fine_category`) takes precedence and maps through
    ``vocab.FINE_TO_SUPER``; otherwise the label is looked up as a fine category, then in
    :data:`OOV_SUPER_CATEGORIES` (toilet -> super_bathroom_fixtures, bench -> super_seating_furniture, ...),
    then in :data:`SUPER_SYNONYMS` (so a raw super label such as ``"storage_furniture"`` also works).
    """
    if fine is not None:
        if fine not in FINE_TO_SUPER:
            raise ValueError(
                f"super_category got fine={fine!r}, which is not a vocabulary fine category. "
                f"Allowed: one of {', '.join(FINE_CATEGORIES)} (or None to derive it from the label)."
            )
        return FINE_TO_SUPER[fine]
    key = normalize_label(label)
    cat = CATEGORY_SYNONYMS.get(key)
    if cat is not None:
        return FINE_TO_SUPER[cat]
    return OOV_SUPER_CATEGORIES.get(key) or SUPER_SYNONYMS.get(key)

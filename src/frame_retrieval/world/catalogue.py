"""The embedded world's asset catalogue: categories, sub-types, dimensions, material parts, PBR values.

Everything here is *raw metadata*, the kind an asset database (HSSD, ProcTHOR) holds: a category label, a super
category label, dimensions in metres, material parts with shader-like names and PBR roughness/metallic values,
an articulatable flag, a style and a colour. No attribute label is decided here: labels come from
:func:`frame_retrieval.attributes.label_asset` applied to this metadata.

The tables are hand-written to look like furnished homes: per-category sub-types with typical dimensions, material
recipes (e.g. a dining chair is solid wood, or a metal frame with a fabric seat, ...), and shader names in the
styles real asset packs use (``Oak_Veneer_Mat``, ``Brushed_Steel``, ``Linen_Weave``, but also uninformative ones
like ``Material_017`` or ``Primary2_Mat`` that name no material).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)


# ----------------------------------------------------------------------------------------------- material kinds
@dataclass(frozen=True)
class ShaderStyle:
    """One shader variant of a material kind.

    Attributes:
        name: shader-name stem, e.g. ``"Brushed_Steel"``.
        look: what it looks like, in words (used for simulated perception and captions), e.g. ``"brushed steel"``.
        roughness: (mean, sd) of the PBR roughness.
        metallic: (mean, sd) of the PBR metallic value.
    """

    name: str
    look: str
    roughness: tuple[float, float]
    metallic: tuple[float, float]


def _read_shader_table() -> dict[str, tuple[ShaderStyle, ...]]:
    """The shader variants of every material kind, from the package's ``data/world-shaders.tsv`` (one tab-separated
    row per variant: kind, name, look, roughness mean and sd, metallic mean and sd), in the file's order."""
    text = resources.files("frame_retrieval").joinpath("data", "world-shaders.tsv").read_text(encoding="utf-8")
    kinds: dict[str, list[ShaderStyle]] = {}
    for line in text.splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        kind, name, look, r_mean, r_sd, m_mean, m_sd = line.split("\t")
        style = ShaderStyle(name, look, (float(r_mean), float(r_sd)), (float(m_mean), float(m_sd)))
        kinds.setdefault(kind, []).append(style)
    return {kind: tuple(styles) for kind, styles in kinds.items()}


#: material kind -> shader variants (``data/world-shaders.tsv``). Kinds outside the vocabulary (glass, plastic,
#: stone, ...) are distractors.
MATERIAL_KINDS: dict[str, tuple[ShaderStyle, ...]] = _read_shader_table()

#: Shader names that name no material (real asset packs are full of them). ``{n}`` is a number.
OPAQUE_SHADERS: tuple[str, ...] = (
    "Material_{n:03d}",
    "Default_Mat",
    "Primary{n1}_Mat",
    "Secondary{n1}_Mat",
    "Surface_{n:02d}",
    "lambert{n1}",
    "Base_Color_Mat_{n:02d}",
    "Mat_{n:03d}",
)

#: material kind -> kinds it is visually confused with (simulated perception and the noisy captioner).
MATERIAL_CONFUSIONS: dict[str, tuple[str, ...]] = {
    "wood": ("plastic", "stone", "leather"),
    "metal": ("plastic", "glass", "stone"),
    "fabric": ("leather", "rug", "paper"),
    "leather": ("fabric", "plastic", "wood"),
    "mirror": ("glass", "metal", "screen"),
    "rug": ("fabric", "paper"),
    "ceramic": ("plastic", "stone", "glass"),
    "glass": ("mirror", "plastic", "ceramic"),
    "plastic": ("ceramic", "metal", "wood"),
    "stone": ("ceramic", "wood", "plastic"),
    "paper": ("fabric", "plastic", "wood"),
    "foliage": ("fabric", "plastic"),
    "screen": ("glass", "plastic", "mirror"),
}


# ---------------------------------------------------------------------------------------------------- categories
@dataclass(frozen=True)
class SubType:
    """A sub-type of a category with typical dimensions.

    Attributes:
        name: e.g. ``"dining chair"``.
        dims: typical (width, depth, height) in metres.
        weight: relative share of the category's assets.
        spread: log-normal sd of each dimension.
    """

    name: str
    dims: tuple[float, float, float]
    weight: float = 1.0
    spread: float = 0.12


@dataclass(frozen=True)
class CategorySpec:
    """One raw category of the catalogue.

    Attributes:
        name: the raw category label (HSSD ``main_category``-like), e.g. ``"chest_of_drawers"``.
        super_category: the raw super category label (HSSD ``super_category``-like), or None.
        noun: the plain noun used in captions and perception (``"chest of drawers"``).
        subtypes: sub-types with typical dimensions.
        recipes: (probability, ((material kind, area weight), ...)) material recipes.
        articulatable: probability that an asset has movable parts.
        n_assets: number of assets in the full catalogue.
        synonyms: other nouns a captioner may use.
        features: phrases of visible parts a captioner may mention.
        confusable: raw categories this one can be mistaken for.
    """

    name: str
    super_category: str | None
    noun: str
    subtypes: tuple[SubType, ...]
    recipes: tuple[tuple[float, tuple[tuple[str, float], ...]], ...]
    articulatable: float = 0.0
    n_assets: int = 40
    synonyms: tuple[str, ...] = ()
    features: tuple[str, ...] = ()
    confusable: tuple[str, ...] = ()


def _r(p: float, *parts: tuple[str, float]) -> tuple[float, tuple[tuple[str, float], ...]]:
    return (p, tuple(parts))


def _st(name: str, w: float, d: float, h: float, weight: float = 1.0, spread: float = 0.12) -> SubType:
    return SubType(name, (w, d, h), weight, spread)


_LEGS = ("four tapered legs", "slender legs", "a sturdy base", "a sled base", "turned legs", "hairpin legs")
_DOORS = ("hinged doors with handles", "drawers with pulls", "sliding doors", "a pull-out drawer", "recessed handles")

#: The 19 vocabulary categories and the out-of-vocabulary distractors (bathroom fixtures included).
CATEGORIES: tuple[CategorySpec, ...] = (
    CategorySpec(
        "chair", "seating_furniture", "chair",
        (_st("dining chair", 0.46, 0.52, 0.88, 3.0), _st("armchair", 0.82, 0.82, 0.88, 2.0),
         _st("office chair", 0.62, 0.62, 1.05, 1.0), _st("lounge chair", 0.75, 0.85, 0.78, 1.0),
         _st("accent chair", 0.68, 0.72, 0.82, 1.0), _st("folding chair", 0.45, 0.48, 0.82, 0.4)),
        (_r(0.22, ("wood", 1.0)), _r(0.16, ("wood", 0.6), ("fabric", 0.4)), _r(0.14, ("metal", 0.45), ("fabric", 0.55)),
         _r(0.08, ("metal", 0.4), ("leather", 0.6)), _r(0.05, ("wood", 0.6), ("leather", 0.4)),
         _r(0.12, ("plastic", 0.75), ("metal", 0.25)), _r(0.09, ("metal", 1.0)), _r(0.14, ("fabric", 0.85), ("wood", 0.15))),
        0.02, 260, ("seat", "side chair", "seating piece"), ("a padded seat", "a curved backrest", "armrests", *_LEGS),
        ("stool", "couch"),
    ),
    CategorySpec(
        "table", "support_furniture", "table",
        (_st("dining table", 1.6, 0.9, 0.75, 2.0), _st("coffee table", 1.1, 0.6, 0.42, 2.0),
         _st("side table", 0.5, 0.5, 0.55, 2.0), _st("desk", 1.3, 0.65, 0.75, 1.5),
         _st("console table", 1.2, 0.35, 0.8, 1.0), _st("bistro table", 0.7, 0.7, 0.74, 0.6)),
        (_r(0.32, ("wood", 1.0)), _r(0.18, ("wood", 0.7), ("metal", 0.3)), _r(0.12, ("glass", 0.6), ("metal", 0.4)),
         _r(0.1, ("stone", 0.7), ("metal", 0.3)), _r(0.1, ("metal", 1.0)), _r(0.08, ("plastic", 0.8), ("metal", 0.2)),
         _r(0.1, ("stone", 0.6), ("wood", 0.4))),
        0.08, 230, ("tabletop", "surface", "stand"), ("a rectangular top", "a round top", "a drawer", "a lower shelf", *_LEGS),
        ("counter", "cabinet"),
    ),
    CategorySpec(
        "picture", "decor", "picture",
        (_st("framed print", 0.6, 0.03, 0.8, 3.0), _st("large canvas", 1.2, 0.04, 0.9, 1.5),
         _st("small photo frame", 0.2, 0.02, 0.25, 1.0), _st("framed poster", 0.7, 0.03, 1.0, 1.5),
         _st("gallery panel", 0.9, 0.04, 0.6, 1.0)),
        (_r(0.35, ("paper", 0.8), ("wood", 0.2)), _r(0.25, ("paper", 0.8), ("metal", 0.2)), _r(0.2, ("paper", 0.9), ("glass", 0.1)),
         _r(0.2, ("paper", 1.0))),
        0.0, 420, ("artwork", "wall art", "print", "painting"), ("a slim frame", "a wide mat border", "an abstract motif", "a landscape scene"),
        ("mirror",),
    ),
    CategorySpec(
        "couch", "seating_furniture", "couch",
        (_st("three-seat sofa", 2.1, 0.92, 0.85, 3.0), _st("loveseat", 1.5, 0.88, 0.85, 2.0),
         _st("sectional sofa", 2.8, 1.8, 0.85, 1.0), _st("chaise longue", 1.7, 0.75, 0.8, 0.6),
         _st("daybed sofa", 1.9, 0.85, 0.7, 0.4)),
        (_r(0.5, ("fabric", 0.85), ("wood", 0.15)), _r(0.2, ("leather", 0.85), ("metal", 0.15)),
         _r(0.15, ("fabric", 0.85), ("metal", 0.15)), _r(0.15, ("fabric", 1.0))),
        0.0, 130, ("sofa", "settee", "sofa bed"), ("deep seat cushions", "rolled arms", "tufted back", "plump bolsters"),
        ("chair", "bed"),
    ),
    CategorySpec(
        "cabinet", "storage_furniture", "cabinet",
        (_st("kitchen wall cabinet", 0.8, 0.35, 0.7, 2.0), _st("base cabinet", 0.8, 0.6, 0.9, 2.0),
         _st("bathroom vanity cabinet", 0.9, 0.5, 0.85, 1.0), _st("media console", 1.6, 0.45, 0.5, 1.5),
         _st("sideboard", 1.6, 0.45, 0.85, 1.2), _st("nightstand", 0.5, 0.4, 0.55, 2.0),
         _st("display cabinet", 1.0, 0.4, 1.8, 1.0), _st("shoe cabinet", 0.9, 0.35, 1.0, 0.6)),
        (_r(0.4, ("wood", 0.9), ("metal", 0.1)), _r(0.2, ("wood", 1.0)), _r(0.12, ("wood", 0.7), ("glass", 0.3)),
         _r(0.12, ("metal", 1.0)), _r(0.16, ("plastic", 0.8), ("metal", 0.2))),
        0.85, 200, ("cupboard", "storage unit", "credenza"), _DOORS, ("chest_of_drawers", "counter", "wardrobe", "shelves"),
    ),
    CategorySpec(
        "ceiling_lamp", "lighting", "ceiling lamp",
        (_st("pendant light", 0.4, 0.4, 0.5, 3.0), _st("chandelier", 0.8, 0.8, 0.7, 1.0),
         _st("flush mount light", 0.4, 0.4, 0.15, 2.0), _st("track light", 1.2, 0.1, 0.15, 0.6)),
        (_r(0.35, ("metal", 0.7), ("glass", 0.3)), _r(0.2, ("metal", 1.0)), _r(0.15, ("fabric", 0.6), ("metal", 0.4)),
         _r(0.15, ("glass", 0.8), ("metal", 0.2)), _r(0.15, ("plastic", 0.8), ("metal", 0.2))),
        0.0, 120, ("pendant lamp", "ceiling light", "light fixture"), ("a hanging cord", "a domed shade", "exposed bulbs", "a canopy"),
        ("wall_lamp", "table_lamp"),
    ),
    CategorySpec(
        "chest_of_drawers", "storage_furniture", "chest of drawers",
        (_st("dresser", 1.2, 0.5, 0.85, 2.0), _st("tall chest", 0.8, 0.5, 1.3, 1.0),
         _st("bedside chest", 0.5, 0.4, 0.6, 2.0), _st("lowboy dresser", 1.5, 0.5, 0.7, 0.6)),
        (_r(0.55, ("wood", 0.9), ("metal", 0.1)), _r(0.2, ("wood", 1.0)), _r(0.12, ("plastic", 0.8), ("metal", 0.2)),
         _r(0.13, ("wood", 0.8), ("leather", 0.2))),
        0.95, 120, ("dresser", "bureau", "drawer unit"), ("stacked drawers", "brass pulls", "a plinth base", "recessed handles"),
        ("cabinet", "wardrobe"),
    ),
    CategorySpec(
        "mirror", "mirror", "mirror",
        (_st("wall mirror", 0.8, 0.04, 1.0, 3.0), _st("full-length mirror", 0.6, 0.05, 1.7, 1.0),
         _st("round mirror", 0.65, 0.04, 0.65, 1.5), _st("vanity mirror", 0.9, 0.04, 0.7, 1.0)),
        (_r(0.45, ("mirror", 0.85), ("wood", 0.15)), _r(0.35, ("mirror", 0.85), ("metal", 0.15)), _r(0.2, ("mirror", 1.0))),
        0.0, 90, ("looking glass", "reflective panel"), ("a bevelled edge", "a thin frame", "an ornate frame", "a frameless edge"),
        ("picture",),
    ),
    CategorySpec(
        "bed", "sleeping_furniture", "bed",
        (_st("double bed", 1.6, 2.1, 1.0, 3.0), _st("king bed", 2.0, 2.2, 1.1, 1.5), _st("single bed", 1.0, 2.0, 0.9, 2.0),
         _st("bunk bed", 1.0, 2.0, 1.7, 0.4), _st("platform bed", 1.7, 2.1, 0.7, 1.0)),
        (_r(0.5, ("fabric", 0.6), ("wood", 0.4)), _r(0.2, ("fabric", 0.6), ("metal", 0.4)), _r(0.2, ("fabric", 0.7), ("leather", 0.3)),
         _r(0.1, ("fabric", 1.0))),
        0.0, 110, ("bedstead", "sleeper"), ("a padded headboard", "crisp bedding", "a low footboard", "plump pillows"),
        ("couch",),
    ),
    CategorySpec(
        "potted_plant", "plant", "potted plant",
        (_st("small succulent", 0.15, 0.15, 0.2, 2.0), _st("leafy houseplant", 0.4, 0.4, 0.7, 2.0),
         _st("tall floor plant", 0.6, 0.6, 1.6, 1.5), _st("hanging plant", 0.35, 0.35, 0.5, 0.5)),
        (_r(0.5, ("foliage", 0.7), ("ceramic", 0.3)), _r(0.3, ("foliage", 0.75), ("plastic", 0.25)), _r(0.2, ("foliage", 0.7), ("stone", 0.3))),
        0.0, 110, ("houseplant", "planter", "indoor plant"), ("broad leaves", "a round pot", "trailing vines", "slender fronds"),
        (),
    ),
    CategorySpec(
        "shelves", "storage_furniture", "shelves",
        (_st("bookcase", 0.9, 0.35, 1.9, 2.0), _st("wall shelf", 0.9, 0.25, 0.25, 1.5),
         _st("low shelving unit", 1.2, 0.35, 0.8, 1.5), _st("ladder shelf", 0.7, 0.4, 1.8, 0.6)),
        (_r(0.45, ("wood", 1.0)), _r(0.25, ("wood", 0.6), ("metal", 0.4)), _r(0.15, ("metal", 1.0)), _r(0.15, ("plastic", 0.7), ("wood", 0.3))),
        0.08, 110, ("shelving unit", "bookshelf", "étagère"), ("open shelves", "adjustable shelves", "a cube grid", "a slim frame"),
        ("cabinet", "table"),
    ),
    CategorySpec(
        "table_lamp", "lighting", "table lamp",
        (_st("bedside lamp", 0.3, 0.3, 0.5, 2.0), _st("desk lamp", 0.2, 0.35, 0.45, 1.0), _st("buffet lamp", 0.35, 0.35, 0.7, 1.0)),
        (_r(0.35, ("ceramic", 0.5), ("fabric", 0.5)), _r(0.35, ("metal", 0.6), ("fabric", 0.4)), _r(0.15, ("metal", 1.0)),
         _r(0.15, ("glass", 0.5), ("fabric", 0.5))),
        0.0, 90, ("lamp", "reading lamp", "accent lamp"), ("a drum shade", "an adjustable arm", "a weighted base", "a pleated shade"),
        ("floor_lamp", "ceiling_lamp"),
    ),
    CategorySpec(
        "stool", "seating_furniture", "stool",
        (_st("bar stool", 0.4, 0.4, 0.75, 2.0), _st("step stool", 0.4, 0.35, 0.45, 0.6), _st("footstool", 0.45, 0.45, 0.42, 1.0)),
        (_r(0.35, ("wood", 1.0)), _r(0.3, ("metal", 0.6), ("leather", 0.4)), _r(0.2, ("metal", 1.0)), _r(0.15, ("fabric", 0.7), ("wood", 0.3))),
        0.0, 50, ("seat", "perch"), ("a footrest ring", "a round seat", "splayed legs", "a swivel top"),
        ("chair", "table"),
    ),
    CategorySpec(
        "curtain", "curtain", "curtain",
        (_st("pair of drapes", 1.5, 0.1, 2.4, 2.0), _st("sheer curtain", 1.2, 0.05, 2.2, 1.5), _st("cafe curtain", 1.0, 0.05, 1.2, 0.5)),
        (_r(0.55, ("fabric", 1.0)), _r(0.3, ("fabric", 0.9), ("metal", 0.1)), _r(0.15, ("fabric", 0.9), ("wood", 0.1))),
        0.0, 70, ("drapes", "window treatment", "drapery"), ("soft pleats", "a curtain rod", "tie-backs", "a gauzy weave"),
        (),
    ),
    CategorySpec(
        "counter", "storage_furniture", "counter",
        (_st("kitchen counter", 2.4, 0.65, 0.92, 2.0), _st("kitchen island", 1.8, 0.9, 0.92, 1.0), _st("bar counter", 1.6, 0.55, 1.05, 0.6)),
        (_r(0.35, ("stone", 0.5), ("wood", 0.5)), _r(0.25, ("stone", 0.6), ("metal", 0.4)), _r(0.2, ("wood", 1.0)),
         _r(0.2, ("plastic", 0.6), ("stone", 0.4))),
        0.6, 50, ("countertop", "worktop"), ("a stone worktop", "an overhang", "cabinet doors below", "a waterfall edge"),
        ("cabinet", "table"),
    ),
    CategorySpec(
        "wardrobe", "storage_furniture", "wardrobe",
        (_st("two-door wardrobe", 1.2, 0.6, 2.0, 2.0), _st("large wardrobe", 2.0, 0.62, 2.2, 1.0), _st("armoire", 1.1, 0.6, 1.9, 0.8)),
        (_r(0.6, ("wood", 0.9), ("metal", 0.1)), _r(0.2, ("wood", 0.7), ("mirror", 0.3)), _r(0.2, ("plastic", 0.8), ("metal", 0.2))),
        0.95, 60, ("closet", "armoire", "clothes cupboard"), ("tall hinged doors", "a mirrored door", "a cornice top", "sliding doors"),
        ("cabinet", "chest_of_drawers"),
    ),
    CategorySpec(
        "floor_lamp", "lighting", "floor lamp",
        (_st("standing lamp", 0.4, 0.4, 1.6, 2.0), _st("arc lamp", 1.2, 0.4, 1.9, 0.7), _st("tripod lamp", 0.55, 0.55, 1.5, 1.0)),
        (_r(0.4, ("metal", 0.7), ("fabric", 0.3)), _r(0.3, ("metal", 1.0)), _r(0.3, ("wood", 0.6), ("fabric", 0.4))),
        0.0, 70, ("standard lamp", "standing light"), ("a tall stem", "a linen shade", "a weighted base", "an arched arm"),
        ("table_lamp",),
    ),
    CategorySpec(
        "wall_lamp", "lighting", "wall lamp",
        (_st("wall sconce", 0.15, 0.2, 0.3, 2.0), _st("picture light", 0.5, 0.12, 0.1, 0.5), _st("swing-arm wall lamp", 0.2, 0.5, 0.3, 0.8)),
        (_r(0.5, ("metal", 0.7), ("glass", 0.3)), _r(0.3, ("metal", 1.0)), _r(0.2, ("metal", 0.5), ("fabric", 0.5))),
        0.0, 45, ("sconce", "wall light"), ("a backplate", "a glass globe", "an articulated arm", "an upward shade"),
        ("ceiling_lamp", "table_lamp"),
    ),
    CategorySpec(
        "carpet", "floor_covering", "carpet",
        (_st("area rug", 2.0, 1.4, 0.012, 3.0), _st("runner rug", 2.5, 0.8, 0.01, 1.0), _st("round rug", 1.5, 1.5, 0.012, 1.0),
         _st("bath mat", 0.8, 0.5, 0.01, 1.0), _st("doormat", 0.7, 0.45, 0.012, 0.6)),
        (_r(0.45, ("rug", 1.0)), _r(0.35, ("fabric", 1.0)), _r(0.2, ("rug", 0.8), ("fabric", 0.2))),
        0.0, 150, ("rug", "area rug", "floor covering"), ("a bordered pattern", "fringed ends", "a dense pile", "a geometric motif"),
        (),
    ),
    # ------------------------------------------------------------------ out-of-vocabulary distractors
    CategorySpec(
        "bathtub", "bathroom_fixtures", "bathtub",
        (_st("built-in bathtub", 1.7, 0.75, 0.55, 2.0), _st("freestanding tub", 1.6, 0.8, 0.6, 1.0)),
        (_r(0.7, ("ceramic", 0.85), ("metal", 0.15)), _r(0.3, ("plastic", 0.85), ("metal", 0.15))),
        0.0, 25, ("tub", "bath"), ("a rolled rim", "claw feet", "a chrome faucet"), ("sink",),
    ),
    CategorySpec(
        "toilet", "bathroom_fixtures", "toilet",
        (_st("close-coupled toilet", 0.4, 0.7, 0.8, 2.0), _st("wall-hung toilet", 0.38, 0.55, 0.4, 1.0)),
        (_r(0.8, ("ceramic", 0.9), ("plastic", 0.1)), _r(0.2, ("ceramic", 1.0))),
        0.15, 25, ("wc", "lavatory"), ("a hinged seat", "a flush button", "a cistern"), ("sink",),
    ),
    CategorySpec(
        "sink", "bathroom_fixtures", "sink",
        (_st("pedestal sink", 0.6, 0.45, 0.85, 1.0), _st("vessel basin", 0.45, 0.4, 0.15, 1.0), _st("wall basin", 0.55, 0.4, 0.2, 1.0)),
        (_r(0.55, ("ceramic", 0.8), ("metal", 0.2)), _r(0.3, ("stone", 0.7), ("metal", 0.3)), _r(0.15, ("metal", 1.0))),
        0.0, 30, ("basin", "washbasin"), ("a chrome faucet", "a rounded bowl", "an overflow hole"), ("bathtub",),
    ),
    CategorySpec(
        "shower", "bathroom_fixtures", "shower",
        (_st("shower enclosure", 0.9, 0.9, 2.0, 1.0), _st("walk-in shower", 1.2, 0.9, 2.0, 1.0)),
        (_r(0.7, ("glass", 0.6), ("metal", 0.4)), _r(0.3, ("ceramic", 0.6), ("metal", 0.4))),
        0.1, 15, ("shower stall", "shower cubicle"), ("a rain shower head", "a glass screen", "a tiled tray"), ("bathtub",),
    ),
    CategorySpec("tv", "electronics", "television",
                 (_st("flat-screen tv", 1.2, 0.08, 0.7, 2.0), _st("small tv", 0.7, 0.06, 0.45, 1.0)),
                 (_r(0.8, ("screen", 0.7), ("plastic", 0.3)), _r(0.2, ("screen", 0.7), ("metal", 0.3))),
                 0.0, 30, ("tv", "screen", "flat panel"), ("a thin bezel", "a slim stand"), ("picture", "mirror")),
    CategorySpec("vase", "accessories", "vase",
                 (_st("flower vase", 0.15, 0.15, 0.3, 2.0), _st("floor vase", 0.3, 0.3, 0.8, 0.5), _st("bud vase", 0.08, 0.08, 0.18, 1.0)),
                 (_r(0.5, ("ceramic", 1.0)), _r(0.3, ("glass", 1.0)), _r(0.2, ("metal", 1.0))),
                 0.0, 100, ("urn", "vessel"), ("a slender neck", "a bulbous body", "dried stems"), ("potted_plant",)),
    CategorySpec("clock", "accessories", "clock",
                 (_st("wall clock", 0.35, 0.05, 0.35, 2.0), _st("mantel clock", 0.25, 0.1, 0.2, 1.0)),
                 (_r(0.5, ("metal", 0.6), ("glass", 0.4)), _r(0.3, ("wood", 0.7), ("glass", 0.3)), _r(0.2, ("plastic", 1.0))),
                 0.0, 40, ("timepiece",), ("a round dial", "slim hands"), ("mirror", "picture")),
    CategorySpec("cushion", "textiles", "cushion",
                 (_st("throw pillow", 0.45, 0.15, 0.45, 2.0), _st("bed pillow", 0.7, 0.2, 0.45, 1.0), _st("bolster", 0.6, 0.2, 0.2, 0.4)),
                 (_r(0.7, ("fabric", 1.0)), _r(0.2, ("fabric", 0.8), ("leather", 0.2)), _r(0.1, ("leather", 1.0))),
                 0.0, 160, ("pillow", "throw pillow"), ("piped edges", "a tasselled trim"), ("couch",)),
    CategorySpec("book", "accessories", "book",
                 (_st("hardcover book", 0.16, 0.24, 0.04, 2.0), _st("stack of books", 0.22, 0.3, 0.15, 1.0), _st("magazine", 0.21, 0.28, 0.01, 0.6)),
                 (_r(1.0, ("paper", 1.0)),), 0.0, 120, ("volume", "novel"), ("a cloth spine", "gilt lettering"), ()),
    CategorySpec("basket", "containers", "basket",
                 (_st("wicker basket", 0.4, 0.3, 0.3, 2.0), _st("laundry basket", 0.5, 0.4, 0.6, 1.0)),
                 (_r(0.6, ("wood", 1.0)), _r(0.25, ("fabric", 1.0)), _r(0.15, ("plastic", 1.0))),
                 0.0, 40, ("hamper", "bin"), ("woven sides", "rope handles"), ()),
    CategorySpec("figurine", "accessories", "decorative figurine",
                 (_st("sculpture", 0.15, 0.1, 0.3, 2.0), _st("decorative bowl", 0.3, 0.3, 0.1, 1.0), _st("ornament", 0.1, 0.1, 0.12, 1.0)),
                 (_r(0.4, ("ceramic", 1.0)), _r(0.3, ("metal", 1.0)), _r(0.2, ("stone", 1.0)), _r(0.1, ("wood", 1.0))),
                 0.0, 120, ("sculpture", "ornament", "objet d'art"), ("a sculpted silhouette", "a polished base"), ("vase",)),
    CategorySpec("candle", "accessories", "candle",
                 (_st("pillar candle", 0.08, 0.08, 0.15, 2.0), _st("candle holder", 0.12, 0.12, 0.25, 1.0)),
                 (_r(0.5, ("plastic", 1.0)), _r(0.3, ("glass", 0.6), ("plastic", 0.4)), _r(0.2, ("metal", 1.0))),
                 0.0, 40, ("candlestick", "votive"), ("a wick", "a glass jar"), ()),
    CategorySpec("refrigerator", "appliances", "refrigerator",
                 (_st("fridge freezer", 0.8, 0.7, 1.8, 2.0), _st("under-counter fridge", 0.6, 0.6, 0.85, 0.5)),
                 (_r(0.6, ("metal", 0.8), ("plastic", 0.2)), _r(0.4, ("plastic", 0.8), ("metal", 0.2))),
                 0.9, 25, ("fridge",), ("a freezer drawer", "long handles"), ("wardrobe", "cabinet")),
    CategorySpec("oven", "appliances", "oven",
                 (_st("built-in oven", 0.6, 0.58, 0.6, 1.0), _st("range cooker", 0.9, 0.6, 0.9, 1.0)),
                 (_r(0.7, ("metal", 0.7), ("glass", 0.3)), _r(0.3, ("metal", 0.5), ("plastic", 0.5))),
                 0.9, 20, ("stove", "cooker"), ("control knobs", "a glass door"), ("cabinet",)),
    CategorySpec("microwave", "appliances", "microwave",
                 (_st("countertop microwave", 0.5, 0.4, 0.3, 1.0),),
                 (_r(0.6, ("metal", 0.6), ("glass", 0.4)), _r(0.4, ("plastic", 0.7), ("glass", 0.3))),
                 0.9, 15, ("microwave oven",), ("a keypad", "a glass door"), ()),
    CategorySpec("dishwasher", "appliances", "dishwasher",
                 (_st("built-in dishwasher", 0.6, 0.6, 0.85, 1.0),),
                 (_r(0.7, ("metal", 1.0)), _r(0.3, ("plastic", 0.7), ("metal", 0.3))),
                 0.9, 10, ("dish machine",), ("a flat door", "a control strip"), ("cabinet",)),
    CategorySpec("washing_machine", "appliances", "washing machine",
                 (_st("front-loading washer", 0.6, 0.6, 0.85, 1.0),),
                 (_r(0.7, ("plastic", 0.6), ("metal", 0.4)), _r(0.3, ("metal", 0.8), ("glass", 0.2))),
                 0.8, 10, ("washer",), ("a round porthole door", "a dial"), ()),
    CategorySpec("kitchen_appliance", "appliances", "small kitchen appliance",
                 (_st("coffee machine", 0.25, 0.35, 0.35, 1.0), _st("toaster", 0.3, 0.18, 0.2, 1.0), _st("electric kettle", 0.2, 0.15, 0.25, 1.0)),
                 (_r(0.5, ("metal", 0.6), ("plastic", 0.4)), _r(0.5, ("plastic", 0.8), ("metal", 0.2))),
                 0.1, 50, ("appliance", "gadget"), ("a chrome spout", "a control dial"), ()),
    CategorySpec("towel", "textiles", "towel",
                 (_st("hand towel", 0.4, 0.05, 0.6, 1.0), _st("bath towel", 0.7, 0.06, 0.9, 1.0)),
                 (_r(1.0, ("fabric", 1.0)),), 0.0, 40, ("bath sheet", "washcloth"), ("a folded edge", "a terry loop"), ("curtain",)),
    CategorySpec("bowl", "kitchenware", "bowl",
                 (_st("serving bowl", 0.25, 0.25, 0.1, 1.0), _st("fruit bowl", 0.3, 0.3, 0.12, 1.0)),
                 (_r(0.5, ("ceramic", 1.0)), _r(0.25, ("glass", 1.0)), _r(0.25, ("wood", 1.0))),
                 0.0, 50, ("dish",), ("a wide rim",), ("vase",)),
    CategorySpec("bottle", "kitchenware", "bottle",
                 (_st("wine bottle", 0.08, 0.08, 0.3, 1.0), _st("soap dispenser", 0.07, 0.07, 0.18, 1.0), _st("oil bottle", 0.06, 0.06, 0.25, 1.0)),
                 (_r(0.6, ("glass", 1.0)), _r(0.4, ("plastic", 1.0))),
                 0.0, 60, ("flask", "dispenser"), ("a narrow neck", "a pump top"), ("vase",)),
    CategorySpec("cup", "kitchenware", "cup",
                 (_st("coffee mug", 0.1, 0.08, 0.1, 1.0), _st("drinking glass", 0.08, 0.08, 0.12, 1.0)),
                 (_r(0.6, ("ceramic", 1.0)), _r(0.4, ("glass", 1.0))), 0.0, 40, ("mug", "tumbler"), ("a loop handle",), ("bowl",)),
    CategorySpec("plate", "kitchenware", "plate",
                 (_st("dinner plate", 0.27, 0.27, 0.03, 1.0), _st("serving platter", 0.4, 0.3, 0.03, 0.5)),
                 (_r(0.8, ("ceramic", 1.0)), _r(0.2, ("wood", 1.0))), 0.0, 30, ("dish", "platter"), ("a glazed rim",), ("bowl",)),
    CategorySpec("cookware", "kitchenware", "cooking pot",
                 (_st("saucepan", 0.35, 0.2, 0.15, 1.0), _st("frying pan", 0.45, 0.28, 0.08, 1.0)),
                 (_r(0.7, ("metal", 1.0)), _r(0.3, ("metal", 0.7), ("plastic", 0.3))), 0.0, 30, ("pan", "pot"), ("a long handle",), ()),
    CategorySpec("trash_can", "containers", "trash can",
                 (_st("pedal bin", 0.3, 0.3, 0.5, 1.0), _st("wastebasket", 0.28, 0.28, 0.35, 1.0)),
                 (_r(0.5, ("metal", 1.0)), _r(0.5, ("plastic", 1.0))), 0.3, 30, ("bin", "waste bin"), ("a swing lid", "a foot pedal"), ()),
    CategorySpec("box", "containers", "storage box",
                 (_st("storage box", 0.35, 0.25, 0.2, 1.0), _st("keepsake box", 0.2, 0.15, 0.1, 1.0)),
                 (_r(0.5, ("paper", 1.0)), _r(0.3, ("wood", 1.0)), _r(0.2, ("plastic", 1.0))), 0.3, 40, ("crate", "container"), ("a fitted lid",), ()),
    CategorySpec("laptop", "electronics", "laptop",
                 (_st("laptop computer", 0.35, 0.25, 0.02, 1.0),),
                 (_r(0.7, ("metal", 0.6), ("screen", 0.4)), _r(0.3, ("plastic", 0.6), ("screen", 0.4))), 0.4, 20, ("notebook computer",),
                 ("a hinged screen",), ()),
    CategorySpec("speaker", "electronics", "speaker",
                 (_st("bookshelf speaker", 0.2, 0.22, 0.3, 1.0), _st("smart speaker", 0.12, 0.12, 0.18, 1.0)),
                 (_r(0.5, ("fabric", 0.5), ("plastic", 0.5)), _r(0.5, ("wood", 0.6), ("fabric", 0.4))), 0.0, 30, ("loudspeaker",),
                 ("a mesh grille",), ()),
    CategorySpec("toy", "toys", "toy",
                 (_st("stuffed toy", 0.25, 0.2, 0.3, 1.0), _st("toy truck", 0.3, 0.15, 0.15, 1.0)),
                 (_r(0.6, ("fabric", 1.0)), _r(0.4, ("plastic", 1.0))), 0.0, 40, ("plaything",), ("button eyes",), ()),
    CategorySpec("blanket", "textiles", "throw blanket",
                 (_st("folded throw", 0.5, 0.4, 0.1, 1.0), _st("knitted blanket", 1.2, 0.8, 0.05, 1.0)),
                 (_r(1.0, ("fabric", 1.0)),), 0.0, 40, ("throw", "coverlet"), ("fringed edges",), ("carpet",)),
    CategorySpec("coat_rack", "accessories", "coat rack",
                 (_st("standing coat rack", 0.5, 0.5, 1.8, 1.0), _st("wall hook rail", 0.8, 0.1, 0.15, 1.0)),
                 (_r(0.5, ("wood", 1.0)), _r(0.5, ("metal", 1.0))), 0.0, 20, ("hat stand", "hall tree"), ("turned hooks",), ("floor_lamp",)),
    CategorySpec("bench", "seating_furniture", "bench",
                 (_st("entryway bench", 1.2, 0.4, 0.45, 1.0), _st("end-of-bed bench", 1.3, 0.45, 0.45, 1.0)),
                 (_r(0.5, ("wood", 1.0)), _r(0.3, ("wood", 0.5), ("fabric", 0.5)), _r(0.2, ("metal", 0.4), ("leather", 0.6))), 0.0, 30,
                 ("settle", "bench seat"), ("a slatted seat", "a lower shelf"), ("table", "couch")),
    CategorySpec("ottoman", "seating_furniture", "ottoman",
                 (_st("pouf", 0.5, 0.5, 0.4, 1.0), _st("storage ottoman", 0.8, 0.5, 0.45, 1.0)),
                 (_r(0.6, ("fabric", 1.0)), _r(0.4, ("leather", 1.0))), 0.2, 25, ("pouf", "footrest"), ("a tufted top",), ("stool", "couch")),
    CategorySpec("serving_cart", "support_furniture", "serving cart",
                 (_st("bar cart", 0.8, 0.45, 0.85, 1.0), _st("kitchen trolley", 0.6, 0.4, 0.9, 1.0)),
                 (_r(0.6, ("metal", 0.7), ("glass", 0.3)), _r(0.4, ("wood", 0.6), ("metal", 0.4))), 0.0, 15, ("trolley", "bar cart"),
                 ("caster wheels", "two tiers"), ("table", "shelves")),
    CategorySpec("radiator", "appliances", "radiator",
                 (_st("panel radiator", 1.0, 0.1, 0.6, 1.0), _st("column radiator", 0.8, 0.12, 0.6, 1.0)),
                 (_r(1.0, ("metal", 1.0)),), 0.0, 15, ("heater",), ("vertical columns",), ()),
)

CATEGORY_BY_NAME: dict[str, CategorySpec] = {c.name: c for c in CATEGORIES}

STYLES: tuple[str, ...] = (
    "modern", "contemporary", "rustic", "industrial", "Scandinavian", "mid-century modern", "traditional",
    "bohemian", "minimalist", "farmhouse", "art deco", "coastal",
)
COLOURS: tuple[str, ...] = (
    "white", "black", "charcoal grey", "light grey", "beige", "cream", "navy blue", "sage green", "terracotta",
    "mustard yellow", "warm brown", "natural honey", "blush pink", "teal", "burgundy", "olive",
)


# ------------------------------------------------------------------------------------------------------- assets
@dataclass
class Part:
    """One material part of an asset.

    Attributes:
        shader: the shader-like name as a real asset would store it (may name no material).
        kind: the true material kind (what it looks like), e.g. ``"wood"``.
        look: the visible look in words, e.g. ``"brushed steel"``.
        roughness: PBR roughness in [0, 1].
        metallic: PBR metallic in [0, 1].
        weight: share of the visible surface, the parts of an asset sum to 1.
    """

    shader: str
    kind: str
    look: str
    roughness: float
    metallic: float
    weight: float


@dataclass
class Asset:
    """One catalogue asset (raw metadata only; labels come from :mod:`frame_retrieval.attributes`).

    Attributes:
        asset_id: e.g. ``"a0123_chair"``.
        category: raw category label.
        super_category: raw super category label, or None.
        subtype: sub-type name.
        dims: (width, depth, height) in metres.
        parts: 1-3 material parts.
        articulatable: whether it has movable parts (doors, drawers, lids).
        style: aesthetic style.
        colour: dominant colour.
        popularity: relative probability of being picked among its category's assets (heavy-tailed).
        features: visible features (phrases).
    """

    asset_id: str
    category: str
    super_category: str | None
    subtype: str
    dims: tuple[float, float, float]
    parts: list[Part]
    articulatable: bool
    style: str
    colour: str
    popularity: float
    features: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The raw metadata as written to ``assets.json``."""
        return {
            "asset_id": self.asset_id,
            "category": self.category,
            "super_category": self.super_category,
            "subtype": self.subtype,
            "dims": [round(float(x), 4) for x in self.dims],
            "materials": [
                {
                    "name": p.shader,
                    "kind": p.kind,
                    "look": p.look,
                    "roughness": round(p.roughness, 4),
                    "metallic": round(p.metallic, 4),
                    "weight": round(p.weight, 4),
                }
                for p in self.parts
            ],
            "articulatable": self.articulatable,
            "style": self.style,
            "colour": self.colour,
            "popularity": round(self.popularity, 6),
            "features": list(self.features),
        }


#: catalogue scale per world size (share of each category's full asset count).
CATALOGUE_SCALE: dict[str, float] = {"full": 2.0, "small": 0.5}
#: Zipf exponent of asset popularity within a category.
POPULARITY_EXPONENT = 0.7
#: probability that a part's shader name names no material.
OPAQUE_SHADER_RATE = 0.35


def _pick(rng: np.random.Generator, weights: list[float]) -> int:
    p = np.asarray(weights, dtype=np.float64)
    return int(rng.choice(len(p), p=p / p.sum()))


def _shader_name(rng: np.random.Generator, style: ShaderStyle) -> str:
    if rng.random() < OPAQUE_SHADER_RATE:
        tmpl = OPAQUE_SHADERS[int(rng.integers(len(OPAQUE_SHADERS)))]
        return tmpl.format(n=int(rng.integers(1, 400)), n1=int(rng.integers(1, 6)))
    suffix = ("", "", "_01", "_02", "_Mat", "_Tex", "_v2")[int(rng.integers(7))]
    return style.name + suffix


def _make_asset(rng: np.random.Generator, spec: CategorySpec, index: int, rank: int) -> Asset:
    st = spec.subtypes[_pick(rng, [s.weight for s in spec.subtypes])]
    dims = tuple(float(np.clip(d * np.exp(rng.normal(0.0, st.spread)), 0.005, 6.0)) for d in st.dims)
    recipe = spec.recipes[_pick(rng, [r[0] for r in spec.recipes])][1]
    raw_w = np.array([w for _, w in recipe], dtype=np.float64) * np.exp(rng.normal(0.0, 0.2, len(recipe)))
    raw_w /= raw_w.sum()
    parts: list[Part] = []
    for (kind, _), w in zip(recipe, raw_w, strict=True):
        style = MATERIAL_KINDS[kind][int(rng.integers(len(MATERIAL_KINDS[kind])))]
        rough = float(np.clip(rng.normal(*style.roughness), 0.0, 1.0))
        metal = float(np.clip(rng.normal(*style.metallic), 0.0, 1.0)) if style.metallic[0] > 0 else 0.0
        parts.append(Part(_shader_name(rng, style), kind, style.look, round(rough, 4), round(metal, 4), float(w)))
    n_feat = int(rng.integers(1, 3))
    feats = [spec.features[int(i)] for i in rng.choice(len(spec.features), size=min(n_feat, len(spec.features)), replace=False)] if spec.features else []
    return Asset(
        asset_id=f"a{index:05d}_{spec.name}",
        category=spec.name,
        super_category=spec.super_category,
        subtype=st.name,
        dims=(round(dims[0], 4), round(dims[1], 4), round(dims[2], 4)),
        parts=parts,
        articulatable=bool(rng.random() < spec.articulatable),
        style=STYLES[int(rng.integers(len(STYLES)))],
        colour=COLOURS[int(rng.integers(len(COLOURS)))],
        popularity=float(1.0 / (rank + 1) ** POPULARITY_EXPONENT),
        features=feats,
    )


def build_catalogue(rng: np.random.Generator, size: str) -> list[Asset]:
    """Generate the asset catalogue.

    Args:
        rng: the catalogue's random stream.
        size: ``"full"`` or ``"small"`` (the small world uses a proportionally smaller catalogue).

    Returns:
        the assets, grouped by category in :data:`CATEGORIES` order; ids are ``a<5 digits>_<category>``.
    """
    scale = CATALOGUE_SCALE[size]
    assets: list[Asset] = []
    for spec in CATEGORIES:
        n = max(4, round(spec.n_assets * scale))
        for rank in range(n):
            assets.append(_make_asset(rng, spec, len(assets), rank))
    logger.info("catalogue: %d assets over %d categories", len(assets), len(CATEGORIES))
    return assets

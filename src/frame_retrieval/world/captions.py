"""A noisy six-field captioner (Type, Style, Materials, Features, Atmosphere, Descriptors), like the paper's.

It imitates a vision-language model writing catalogue copy from a rendering: it names the object by a synonym or
sub-type (and sometimes by a look-alike category), describes materials as they look (omitting some, confusing
others, never reading shader names), adds size words from what it sees, and pads with evocative filler. One
caption per asset; the short caption is the Type field.
"""

from __future__ import annotations

import math

import numpy as np

from frame_retrieval.world.catalogue import CATEGORY_BY_NAME, MATERIAL_CONFUSIONS, MATERIAL_KINDS, Asset

FIELDS: tuple[str, ...] = ("Type", "Style", "Materials", "Features", "Atmosphere", "Descriptors")

#: captioner noise (per asset)
P_TYPE_SYNONYM = 0.35
P_TYPE_CONFUSION = 0.06
P_MATERIAL_OMIT = 0.3
P_MATERIAL_CONFUSE = 0.15
P_SIZE_WORD = 0.55

_STYLE_PHRASES = (
    "{s} design with clean, considered lines",
    "{s} aesthetic with a timeless, understated character",
    "a refined {s} sensibility with crafted details",
    "{s} styling that balances form and function",
    "an elegant take on {s} design",
)
_ATMOSPHERE = (
    "Creates a warm, inviting ambience for relaxed everyday living",
    "Brings calm sophistication to a serene, light-filled space",
    "Adds a welcoming focal point to a cosy gathering spot",
    "Lends quiet luxury to a tranquil retreat",
    "Evokes a relaxed, lived-in charm for slow mornings",
    "Infuses a space with understated, gallery-like poise",
    "Sets a convivial mood for lively evenings with friends",
    "Offers a restful, grounded feel in a peaceful corner",
)
_SETTINGS = (
    "in a sunlit living room", "in a modern loft", "in a quiet bedroom", "in a family kitchen", "in a boutique hotel",
    "in a city apartment", "in a country cottage", "in a minimalist studio",
)
_ADJECTIVES = (
    "elegant", "inviting", "refined", "timeless", "understated", "sculptural", "serene", "luxurious", "airy", "warm",
    "graceful", "bold", "organic", "crisp", "tactile", "harmonious", "charming", "sleek",
)
_FINISH = {"glossy": ("high-gloss", "lustrous", "polished"), "satin": ("satin", "soft-sheen", "eggshell"), "matte": ("matte", "brushed", "flat")}


def _size_word(asset: Asset, rng: np.random.Generator) -> str | None:
    w, d, h = (x * math.exp(float(rng.normal(0.0, 0.2))) for x in asset.dims)
    extent = max(w, d, h)
    if h > 1.4 and h > max(w, d):
        return ("towering", "tall", "statuesque")[int(rng.integers(3))]
    if max(w, d) > 1.6:
        return ("generously proportioned", "expansive", "wide")[int(rng.integers(3))]
    if extent < 0.45:
        return ("petite", "compact", "small")[int(rng.integers(3))]
    if extent < 1.2:
        return ("mid-sized", "modestly scaled", "medium")[int(rng.integers(3))]
    return ("substantial", "large", "ample")[int(rng.integers(3))]


def _finish_word(roughness: float) -> str:
    key = "glossy" if roughness < 0.33 else ("matte" if roughness > 0.67 else "satin")
    return _FINISH[key][int(roughness * 1000) % 3]


def caption_asset(asset: Asset, rng: np.random.Generator) -> tuple[str, str]:
    """Caption one asset.

    Args:
        asset: the catalogue asset.
        rng: the asset's own captioning stream.

    Returns:
        (full six-field caption, short caption = the Type field's text).
    """
    spec = CATEGORY_BY_NAME[asset.category]
    # Type: sub-type, a synonym, or (rarely) a look-alike category
    u = rng.random()
    if spec.confusable and u < P_TYPE_CONFUSION:
        other = CATEGORY_BY_NAME[spec.confusable[int(rng.integers(len(spec.confusable)))]]
        noun = other.subtypes[int(rng.integers(len(other.subtypes)))].name
    elif spec.synonyms and u < P_TYPE_CONFUSION + P_TYPE_SYNONYM:
        noun = spec.synonyms[int(rng.integers(len(spec.synonyms)))]
    else:
        noun = asset.subtype
    size = _size_word(asset, rng) if rng.random() < P_SIZE_WORD else None
    colour = asset.colour if rng.random() < 0.6 else None
    lead = " ".join(x for x in (size, colour, noun) if x)
    type_text = f"{lead[0].upper()}{lead[1:]} with {asset.features[0] if asset.features else 'a distinctive silhouette'}"
    style_text = _STYLE_PHRASES[int(rng.integers(len(_STYLE_PHRASES)))].format(s=asset.style)
    style_text = style_text[0].upper() + style_text[1:]
    # Materials: as seen, with omissions and confusions
    mats: list[str] = []
    for p in sorted(asset.parts, key=lambda q: -q.weight):
        if mats and rng.random() < P_MATERIAL_OMIT:
            continue
        look = p.look
        if rng.random() < P_MATERIAL_CONFUSE:
            alt = MATERIAL_CONFUSIONS[p.kind]
            kind = alt[int(rng.integers(len(alt)))]
            look = MATERIAL_KINDS[kind][int(rng.integers(len(MATERIAL_KINDS[kind])))].look
        mats.append(f"{_finish_word(p.roughness)} {look}")
    mat_text = ("Crafted from " if rng.random() < 0.5 else "Rendered in ") + (" with ".join(mats) if mats else "a tactile blend of materials")
    feats = list(asset.features[1:]) + ([spec.features[int(rng.integers(len(spec.features)))]] if spec.features else [])
    feat_text = ", ".join(dict.fromkeys(feats)) or "thoughtfully proportioned details"
    feat_text = feat_text[0].upper() + feat_text[1:]
    atmo = f"{_ATMOSPHERE[int(rng.integers(len(_ATMOSPHERE)))]} {_SETTINGS[int(rng.integers(len(_SETTINGS)))]}"
    n_adj = int(rng.integers(3, 6))
    adjs = [_ADJECTIVES[int(i)] for i in rng.choice(len(_ADJECTIVES), size=n_adj, replace=False)]
    if size and rng.random() < 0.3:
        adjs[-1] = size
    desc = ", ".join(adjs)
    values = (type_text, style_text, mat_text, feat_text, atmo, desc[0].upper() + desc[1:])
    caption = "\n".join(f"{k}: {v}" for k, v in zip(FIELDS, values, strict=True))
    return caption, type_text

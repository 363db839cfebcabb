"""mat_* labels from material (shader) names and from product names, by keyword rules kept as data.

A name is split into lower-case tokens (CamelCase, digits, ``_``, spaces and punctuation all separate tokens:
``"SMOOTHWOODWood2"`` -> ``smoothwood wood 2``, ``"Pan_Primary4_Mat (CastIron)"`` -> ``pan primary 4 mat cast
iron``). Keyword patterns (the values of the tables below) match tokens:

- ``"oak"``: the token ``oak`` or its plural (``oaks``, ``oakes``);
- ``"upholster*"``: any token that starts with ``upholster``;
- ``"*wood"``: any token that ends with ``wood`` (plywood, hardwood, smoothwood);
- ``"wool pile"``: consecutive tokens (phrases are matched first and consume their tokens).

Rules, in order (decisions are explained in docs/attributes.md, "Materials"):

1. :data:`EXCLUDED_PHRASES` are removed first (``metallic smoothness`` is a Unity texture channel, ``metallic``
   a finish (its own attribute), ``robin egg`` a colour, ``boxwood`` a plant ...).
2. Strong keywords (:data:`MATERIAL_KEYWORDS` for the 7 vocabulary materials, :data:`OTHER_MATERIAL_KEYWORDS` for
   recognised materials outside the vocabulary: plastic, glass, stone, ...) give the name's materials.
3. A strong keyword next to an appearance marker (``fake leather``, ``faux wood``, ``wood grain``, ``marble
   effect``) names a LOOK, not a substance: it counts only when the name names no other substance.
   So ``FakeLeather`` -> leather, ``WoodGrain_Brown`` -> wood, but ``Wood_Grain_Plastic`` -> plastic only.
4. Weak keywords apply only when nothing strong was found: ``tile`` -> ceramic (so ``CreamMarbleTiles`` is marble,
   ``bathroomTilesBlue`` ceramic); in shader names, textile object nouns (pillow, blanket, bedsheet, curtain,
   towel, mattress) -> fabric.
5. In PRODUCT names ``gold``, ``silver`` and ``slate`` are colour words ("Rose Gold", "Pineapple, gold",
   "Platform Bed, Slate") and are ignored (:data:`PRODUCT_NAME_IGNORED`); in shader names they are materials.
   Food/soap words (:data:`SHADER_ONLY_OTHER`) and use phrases such as "paper holder"
   (:data:`PRODUCT_NAME_EXCLUDED_PHRASES`) are not material evidence in product names. Textile object nouns are
   not used for product names either (a product name must name the material itself).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Final, Literal

from frame_retrieval.vocab import MATERIALS

NameKind = Literal["shader", "product"]

# fmt: off
#: vocabulary material -> strong keyword patterns (see the module docstring for the pattern syntax).
MATERIAL_KEYWORDS: Final[dict[str, tuple[str, ...]]] = {
    "mat_metal": (
        "metal", "metal*", "*metal", "metall", "steel", "*steel", "stainless", "iron", "chrome",
        "chromed", "chromium", "brass", "bronze", "copper", "alumin*", "nickel", "zinc", "pewter", "tin",
        "tinfoil", "foil", "titanium", "gold", "silver", "meta",  # "meta": truncated in ProcTHOR's BlackSmoothMeta
    ),
    "mat_wood": (
        "wood", "wooden", "*wood", "woodgrain*", "woodwork*", "timber", "oak", "oaken", "walnut", "pine", "beech",
        "birch", "maple", "teak", "mahogany", "ash", "elm", "cedar", "acacia", "sheesham", "rosewood", "ebony",
        "bamboo", "veneer*", "plywood", "mdf", "chipboard", "particleboard", "hardboard", "parquet*", "holz*",
        "bois", "lumber",
    ),
    "mat_fabric": (
        "fabric*", "fabirc", "cloth", "textile*", "upholster*", "linen*", "cotton", "velvet*", "velour", "wool",
        "woollen", "woolen", "felt", "tweed", "chenille", "jacquard", "boucle", "polyester", "microfib*",
        "denim", "silk*", "knit*", "crochet*", "canvas", "burlap", "hessian", "flannel", "fleece", "macrame",
    ),
    "mat_mirror": ("mirror*",),
    "mat_leather": ("leather*", "*leather", "pleather", "suede", "nubuck", "cuir", "leder"),
    "mat_rug": ("rug", "carpet*", "*carpet", "wool pile", "kilim", "dhurrie", "doormat"),
    "mat_ceramic": (
        "ceramic*", "porcelain*", "stoneware", "earthenware", "terracotta", "terra cotta", "bone china",
        "faience", "majolica", "keramik",
    ),
}

#: recognised materials OUTSIDE the vocabulary -> patterns. They make a name "recognised" (closed-world negatives,
#: product-name negatives) and they are the "other substance" of rules 3 and 4.
OTHER_MATERIAL_KEYWORDS: Final[dict[str, tuple[str, ...]]] = {
    "plastic": ("plastic*", "plasitc", "acrylic", "vinyl", "pvc", "polypropylene", "resin", "melamine",
                "silicone", "rubber*", "foam"),
    "glass": ("glass", "glassware", "crystal", "perspex"),
    "stone": ("marble*", "granite*", "stone", "*stone", "slate", "quartz", "terrazzo", "travertine", "onyx"),
    "masonry": ("concrete", "cement", "brick", "brickwork", "drywall*", "*drywall", "plaster", "stucco"),
    "paper": ("paper*", "cardboard"),
    "plant_fibre": ("wicker", "rattan", "seagrass", "jute", "water hyacinth", "willow", "raffia", "straw"),
    "wax": ("wax",),
    "soap": ("soap",),
    "organic": ("apple", "bread", "potato", "lettuce", "tomato", "egg", "leaves", "leaf", "soil"),
}

#: weak keywords: used only when no strong keyword matched (rule 4).
WEAK_MATERIAL_KEYWORDS: Final[dict[str, tuple[str, ...]]] = {
    "mat_ceramic": ("tile",),
}

#: weak, shader names only: a material named after a textile object is that object's cloth.
TEXTILE_OBJECT_KEYWORDS: Final[tuple[str, ...]] = (
    "pillow", "blanket", "bedsheet", "sheet", "duvet", "curtain", "drape", "towel", "mattress",
)

#: removed before any matching (rule 1).
EXCLUDED_PHRASES: Final[tuple[str, ...]] = (
    "metallic smoothness", "metallic", "metallics", "metalness", "robin egg", "boxwood", "hollywood", "wormwood",
    "dogwood", "rose gold", "pewter grey", "pewter gray", "west elm", "westwood", "bamboo plant", "bamboo tree",
    "lucky bamboo", "canvas art", "canvas print", "canvas painting", "canvas oil", "on canvas",
)

#: recognised non-vocabulary groups used for SHADER names only: in product names these words describe use, shape
#: or colour ("Bread Bin", "Soap Dispenser", "Egg Shaped", "APPLE iMac", "Silver Leaf"), not the substance.
SHADER_ONLY_OTHER: Final[tuple[str, ...]] = ("organic", "soap")

#: removed before matching PRODUCT names only: use words (what the product holds) that look like materials.
PRODUCT_NAME_EXCLUDED_PHRASES: Final[tuple[str, ...]] = ("paper holder", "paper bin", "paperclip")

# fmt: on

#: appearance markers (rule 3): before (``faux leather``) or after (``wood grain``) a material keyword.
APPEARANCE_BEFORE: Final[tuple[str, ...]] = ("faux", "fake", "imitation", "artificial", "simulated", "mock")
APPEARANCE_AFTER: Final[tuple[str, ...]] = ("grain", "grains", "effect", "look", "print", "printed", "fake")

#: product names only: colour words that are not evidence of metal (rule 5), and shader-only truncations ("meta").
PRODUCT_NAME_IGNORED: Final[tuple[str, ...]] = ("gold", "golden", "silver", "slate", "meta")

_CAMEL1 = re.compile(r"(?<=[a-z])(?=[A-Z])")
_CAMEL2 = re.compile(r"(?<=[A-Z])(?=[A-Z][a-z])")
_DIGIT = re.compile(r"(?<=[A-Za-z])(?=[0-9])|(?<=[0-9])(?=[A-Za-z])")
_SPLIT = re.compile(r"[^a-z0-9]+")


def tokenize_name(name: str) -> list[str]:
    """Lower-case tokens of a material or product name (``"BlackMetalMat"`` -> ``["black", "metal", "mat"]``)."""
    s = name.replace("&amp;", " ").replace("\u00e9", "e")
    s = _DIGIT.sub(" ", _CAMEL2.sub(" ", _CAMEL1.sub(" ", s)))
    return [t for t in _SPLIT.split(s.lower()) if t]


@dataclass(frozen=True)
class _Pattern:
    kind: Literal["exact", "prefix", "suffix", "phrase"]
    text: tuple[str, ...]

    def matches(self, token: str) -> bool:
        w = self.text[0]
        if self.kind == "exact":
            return token == w or token == w + "s" or token == w + "es"
        if self.kind == "prefix":
            return token.startswith(w)
        if self.kind == "suffix":
            return token.endswith(w) and token != w
        return False


def _parse(pattern: str) -> _Pattern:
    p = pattern.strip().lower()
    if " " in p:
        return _Pattern("phrase", tuple(p.split()))
    if p.endswith("*"):
        return _Pattern("prefix", (p[:-1],))
    if p.startswith("*"):
        return _Pattern("suffix", (p[1:],))
    return _Pattern("exact", (p,))


def _compile(table: dict[str, tuple[str, ...]]) -> list[tuple[str, _Pattern]]:
    return [(target, _parse(p)) for target, pats in table.items() for p in pats]


_STRONG = _compile({**MATERIAL_KEYWORDS, **{f"other:{k}": v for k, v in OTHER_MATERIAL_KEYWORDS.items()}})
_STRONG_PRODUCT = [(t, p) for t, p in _STRONG if t.removeprefix("other:") not in SHADER_ONLY_OTHER]
_WEAK = _compile(WEAK_MATERIAL_KEYWORDS)
_TEXTILE = _compile({"mat_fabric": TEXTILE_OBJECT_KEYWORDS})
_EXCLUDED = [tuple(p.split()) for p in EXCLUDED_PHRASES]


@dataclass(frozen=True)
class MaterialMatch:
    """What the rules read in one name.

    Attributes:
        vocab: vocabulary materials named (``mat_*``).
        other: recognised non-vocabulary materials named (``"plastic"``, ``"glass"``, ...).
    """

    vocab: frozenset[str]
    other: frozenset[str]

    @property
    def recognised(self) -> bool:
        """True when the name names any material at all (vocabulary or not)."""
        return bool(self.vocab or self.other)


def _remove_phrases(tokens: list[str], phrases: Iterable[tuple[str, ...]]) -> list[str]:
    out = list(tokens)
    for ph in phrases:
        n = len(ph)
        i = 0
        while i + n <= len(out):
            if tuple(out[i : i + n]) == ph:
                out[i : i + n] = ["|"]  # a separator, so the neighbours do not become a phrase
            else:
                i += 1
    return out


def _scan(tokens: list[str], patterns: list[tuple[str, _Pattern]]) -> list[tuple[str, int, int]]:
    """Matches as (target, first token index, last token index); phrases first, each token used once."""
    used = [False] * len(tokens)
    found: list[tuple[str, int, int]] = []
    for target, pat in patterns:
        if pat.kind != "phrase":
            continue
        n = len(pat.text)
        for i in range(len(tokens) - n + 1):
            if not any(used[i : i + n]) and tuple(tokens[i : i + n]) == pat.text:
                found.append((target, i, i + n - 1))
                for j in range(i, i + n):
                    used[j] = True
    for i, tok in enumerate(tokens):
        if used[i]:
            continue
        for target, pat in patterns:
            if pat.kind != "phrase" and pat.matches(tok):
                found.append((target, i, i))
    return found


def _compound_look(first: str, last: str) -> bool:
    """``fakeleather`` / ``woodgrain``: an appearance marker fused onto the keyword token."""
    return any(first.startswith(m) and first != m for m in APPEARANCE_BEFORE) or any(
        last.endswith(m) and last != m for m in APPEARANCE_AFTER
    )


def classify_material_name(name: str, kind: NameKind = "shader") -> MaterialMatch:
    """Apply the keyword rules to one material (``kind="shader"``) or product (``kind="product"``) name."""
    if kind not in ("shader", "product"):
        raise ValueError(f"kind must be 'shader' or 'product'; got {kind!r}.")
    excluded = list(_EXCLUDED)
    if kind == "product":
        excluded += [(w,) for w in PRODUCT_NAME_IGNORED]
        excluded += [tuple(p.split()) for p in PRODUCT_NAME_EXCLUDED_PHRASES]
    tokens = _remove_phrases(tokenize_name(name), excluded)
    substance: set[str] = set()
    look: set[str] = set()
    for target, first, last in _scan(tokens, _STRONG if kind == "shader" else _STRONG_PRODUCT):
        before = tokens[first - 1] if first > 0 else ""
        after = tokens[last + 1] if last + 1 < len(tokens) else ""
        if before in APPEARANCE_BEFORE or after in APPEARANCE_AFTER or _compound_look(tokens[first], tokens[last]):
            look.add(target)
        else:
            substance.add(target)
    chosen = substance or look
    if not chosen:
        weak = _WEAK + (_TEXTILE if kind == "shader" else [])
        chosen = {target for target, _, _ in _scan(tokens, weak)}
    return MaterialMatch(
        vocab=frozenset(t for t in chosen if not t.startswith("other:")),
        other=frozenset(t.removeprefix("other:") for t in chosen if t.startswith("other:")),
    )


def material_labels(names: Sequence[str]) -> dict[str, bool]:
    """All 7 ``mat_*`` labels of an asset from the names of ALL its material parts (closed world).

    A material is True when any name names it, False otherwise. The caller vouches that ``names`` is the complete
    list of the asset's parts and that they are all informative; :func:`label_asset` only uses this closed-world
    reading when every part name is recognised (:attr:`MaterialMatch.recognised`).

    Raises:
        ValueError: ``names`` is empty (no names = unknown materials: omit the labels instead).
    """
    if isinstance(names, str):
        raise TypeError("material_labels expects a sequence of names, not one str; wrap it: material_labels([name]).")
    if len(names) == 0:
        raise ValueError(
            "material_labels needs at least one material name; an asset without names has unknown materials "
            "(omit the mat_* labels rather than calling this)."
        )
    found: set[str] = set()
    for n in names:
        found |= classify_material_name(n, "shader").vocab
    return {m: m in found for m in MATERIALS}


def material_from_product_name(name: str) -> dict[str, bool]:
    """Three-valued ``mat_*`` labels from a product name (e.g. HSSD's second ``labels`` entry).

    Positive for every vocabulary material the name names; when the name names any material (vocabulary or
    recognised other, e.g. "glass", "marble"), every OTHER vocabulary material is negative; ``{}`` (unknown) when
    it names none. ``"Black Metal + Glass Bar Cart"`` -> mat_metal True, the other six False;
    ``"Aston Dining Table"`` -> ``{}``.
    """
    match = classify_material_name(name, "product")
    if not match.recognised:
        return {}
    return {m: m in match.vocab for m in MATERIALS}

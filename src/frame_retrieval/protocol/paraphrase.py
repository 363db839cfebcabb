"""The embedded template paraphraser: 10 frozen natural-language query forms per composition.

Follows the paper's paraphrase rules (appendix C.2, "Paraphrase generation") with deterministic templates
instead of GPT-4o:

* C1 compositions get 10 *direct* requests; C2-C6 get 7 direct and 3 *lightly indirect* requests
  (600 forms in all: 444 direct, 156 indirect).
* Every request contains the composition's head noun verbatim (the fine-category noun, or the super-category
  noun for C5/C6, e.g. "storage furniture", "bathroom fixture").
* Direct requests state every property plainly ("wooden", "made of metal", "with a glossy finish").
  Indirect requests paraphrase one or more non-noun attributes with ordinary physical language
  ("crafted from timber", "with a reflective sheen", "with movable parts"); the head noun is never paraphrased.
* No unguaranteed fact: no colour, room/location, nearby object, owner, construction details, comparatives,
  superlatives, and none of the words "scene", "room", "view", "here", "nearby", "hanging", "compartment",
  "wall" outside the head noun. ``mat_metal`` without ``metallic`` is never rendered as "metallic" (the paper's
  metal note); conversely ``metallic`` without ``mat_metal`` never says "metal".

:func:`check_query_form` enforces all of this on a single text; :func:`generate_query_forms` only emits forms
that pass it, and the tests run the checker over all 600 forms.
"""

from __future__ import annotations

import itertools
import logging
import re
import zlib
from dataclasses import dataclass
from typing import Final, Literal

from frame_retrieval.vocab import COMPOSITIONS, FAMILY_OF, HEAD_NOUNS, Composition, HeadNoun

logger = logging.getLogger(__name__)

QueryKind = Literal["direct", "indirect"]

#: Forms per composition: C1 -> (10 direct, 0 indirect); C2-C6 -> (7 direct, 3 indirect).
N_FORMS: Final[int] = 10
FORMS_PER_CLASS: Final[dict[str, tuple[int, int]]] = {
    "C1": (10, 0),
    "C2": (7, 3),
    "C3": (7, 3),
    "C4": (7, 3),
    "C5": (7, 3),
    "C6": (7, 3),
}

@dataclass(frozen=True)
class SurfaceForms:
    """How one property can be said. ``{be}`` in a phrase becomes "is" or "are" (noun agreement).

    Attributes:
        adj: direct prenominal adjectives ("wooden").
        post: direct postmodifiers ("made of wood").
        ind_adj: lightly indirect prenominal paraphrases ("sizeable").
        ind_post: lightly indirect postmodifier paraphrases ("crafted from timber").
    """

    adj: tuple[str, ...]
    post: tuple[str, ...]
    ind_adj: tuple[str, ...] = ()
    ind_post: tuple[str, ...] = ()

    def all_phrases(self) -> tuple[str, ...]:
        return self.adj + self.post + self.ind_adj + self.ind_post

    def direct_phrases(self) -> tuple[str, ...]:
        return self.adj + self.post

    def indirect_phrases(self) -> tuple[str, ...]:
        return self.ind_adj + self.ind_post


#: property attribute -> its surface forms. Phrases are chosen so that no phrase of one attribute occurs inside a
#: phrase of another (the checker's leak test relies on it).
SURFACE_FORMS: Final[dict[str, SurfaceForms]] = {
    # size
    "size_small": SurfaceForms(
        adj=("small", "little"),
        post=("of small size", "that {be} small"),
        ind_adj=("compact",),
        ind_post=("of modest proportions", "on a modest scale", "modest in size"),
    ),
    "size_medium": SurfaceForms(
        adj=("medium-sized", "mid-sized", "medium"),
        post=("of medium size", "that {be} medium-sized"),
        ind_adj=("moderately sized", "average-sized"),
        ind_post=("of moderate proportions", "of middling size", "of an average size"),
    ),
    "size_large": SurfaceForms(
        adj=("large", "big"),
        post=("of large size", "that {be} large"),
        ind_adj=("sizeable", "generously sized"),
        ind_post=("of generous proportions", "of substantial size", "on a generous scale"),
    ),
    "size_tall": SurfaceForms(
        adj=("tall",),
        post=("that {be} tall", "that stands tall"),
        ind_adj=("high-standing",),
        ind_post=("of considerable height", "with a generous vertical extent", "that rises to a good height"),
    ),
    "size_low": SurfaceForms(
        adj=("low", "low-profile"),
        post=("that {be} low",),
        ind_adj=("squat",),
        ind_post=("of modest height", "with a shallow vertical extent"),
    ),
    "size_wide": SurfaceForms(
        adj=("wide",),
        post=("that {be} wide", "of wide proportions"),
        ind_adj=("broad",),
        ind_post=("of considerable width", "that spans a good width", "with a generous width"),
    ),
    # material
    "mat_metal": SurfaceForms(
        adj=("metal",),
        post=("made of metal", "made from metal"),
        ind_post=("fashioned out of metal", "built from metal", "crafted from metal"),
    ),
    "mat_wood": SurfaceForms(
        adj=("wooden", "wood"),
        post=("made of wood", "made from wood"),
        ind_adj=("timber",),
        ind_post=("crafted from timber", "fashioned out of timber", "built from timber"),
    ),
    "mat_fabric": SurfaceForms(
        adj=("fabric",),
        post=("made of fabric", "covered in fabric"),
        ind_adj=("cloth-covered",),
        ind_post=("upholstered in cloth", "covered in textile", "with a textile covering"),
    ),
    "mat_mirror": SurfaceForms(
        adj=("mirrored",),
        post=("made of mirror glass",),
        ind_post=("faced with reflective glass", "made of reflective glass"),
    ),
    "mat_leather": SurfaceForms(
        adj=("leather",),
        post=("made of leather", "covered in leather"),
        ind_adj=("hide-covered",),
        ind_post=("upholstered in hide", "finished in tanned hide", "covered in animal hide"),
    ),
    "mat_rug": SurfaceForms(
        adj=("pile-woven",),
        post=("made of rug material",),
        ind_post=("with a woven pile surface", "with a tufted pile"),
    ),
    "mat_ceramic": SurfaceForms(
        adj=("ceramic",),
        post=("made of ceramic", "made from ceramic"),
        ind_post=("made of fired clay", "fashioned from fired clay", "crafted from kiln-fired clay"),
    ),
    # roughness
    "roughness_glossy": SurfaceForms(
        adj=("glossy", "shiny"),
        post=("with a glossy surface", "with a glossy finish", "with a shiny finish"),
        ind_adj=("lustrous",),
        ind_post=(
            "with a reflective sheen",
            "with a polished sheen",
            "that catches the light",
            "with a gleaming finish",
        ),
    ),
    "roughness_matte": SurfaceForms(
        adj=("matte",),
        post=("with a matte finish", "with a matte surface"),
        ind_adj=("non-reflective",),
        ind_post=(
            "with a dull, non-reflective finish",
            "with a surface that has no shine",
            "with a flat, unpolished finish",
        ),
    ),
    # metallicity
    "metallic": SurfaceForms(
        adj=("metallic",),
        post=("with a metallic finish", "with a metallic look", "with a metallic surface"),
        ind_post=(
            "with a bright metallic lustre",
            "whose surface has a metallic gleam",
            "with a finish that has a metallic shine",
        ),
    ),
    # articulatability
    "articulatable": SurfaceForms(
        adj=("articulated",),
        post=("that {be} articulated", "that can be articulated"),
        ind_post=("with movable parts", "with parts that can move", "with moving parts"),
    ),
}

#: Request templates. ``{the}`` = definite noun phrase, ``{a}`` = indefinite noun phrase, ``{be}`` = is/are.
TEMPLATES: Final[tuple[str, ...]] = (
    "Find {the}.",
    "Locate {a}.",
    "Where {be} {the}?",
    "Can you find {a}?",
    "Show me {the}.",
    "I am looking for {a}.",
    "Take me to {the}.",
    "Please find {a}.",
    "Help me locate {the}.",
    "Point me to {the}.",
    "Go to {the}.",
    "I need to find {a}.",
    "Could you locate {the} for me?",
    "Search for {a}.",
    "Navigate to {the}.",
    "Please locate {the}.",
)

# ---- the rules -------------------------------------------------------------------------------------------------

#: The prompt's banned words (allowed only inside the head noun).
BANNED_WORDS: Final[frozenset[str]] = frozenset(
    {"scene", "scenes", "room", "rooms", "view", "here", "nearby", "hanging", "compartment", "compartments",
     "wall", "walls"}
)  # fmt: skip
COLOUR_WORDS: Final[frozenset[str]] = frozenset(
    {
        "red", "orange", "yellow", "green", "blue", "purple", "violet", "pink", "brown", "black", "white", "grey",
        "gray", "beige", "cream", "ivory", "gold", "golden", "silver", "navy", "teal", "turquoise", "tan", "maroon",
        "colour", "color", "colored", "coloured", "dark", "light-coloured",
    }
)  # fmt: skip
LOCATION_WORDS: Final[frozenset[str]] = frozenset(
    {
        "kitchen", "bedroom", "bathroom", "living", "dining", "hallway", "hall", "office", "garage", "corridor",
        "lobby", "nursery", "upstairs", "downstairs", "corner", "floor", "ceiling", "ground", "window", "next",
        "beside", "near", "behind", "under", "underneath", "above", "below", "inside", "outside", "there", "left",
        "right", "top", "between", "against", "opposite", "entrance",
    }
)  # fmt: skip
CONSTRUCTION_WORDS: Final[frozenset[str]] = frozenset(
    {"door", "doors", "drawer", "drawers", "handle", "handles", "panel", "panels", "knob", "knobs", "leg", "legs",
     "hinge", "hinges", "hinged", "shelf", "cushion", "cushions"}
)  # fmt: skip
COMPARATIVE_WORDS: Final[frozenset[str]] = frozenset(
    {"more", "most", "less", "least", "than", "bigger", "biggest", "larger", "largest", "smaller", "smallest",
     "taller", "tallest", "wider", "widest", "higher", "highest", "lower", "lowest", "shorter", "shortest",
     "best", "worst"}
)  # fmt: skip
META_WORDS: Final[frozenset[str]] = frozenset(
    {"label", "labels", "labelled", "labeled", "attribute", "attributes", "annotation", "annotations", "annotated",
     "benchmark", "dataset", "category", "composition"}
)  # fmt: skip
OWNER_WORDS: Final[frozenset[str]] = frozenset(
    {"my", "mine", "his", "her", "hers", "their", "our", "ours", "owner", "favourite", "favorite", "used", "usual",
     "old", "new", "contains", "containing", "full", "empty"}
)  # fmt: skip

_WORD_LISTS: Final[tuple[tuple[str, frozenset[str]], ...]] = (
    ("banned word", BANNED_WORDS),
    ("colour word", COLOUR_WORDS),
    ("room/location word", LOCATION_WORDS),
    ("construction detail", CONSTRUCTION_WORDS),
    ("comparative/superlative", COMPARATIVE_WORDS),
    ("annotation/benchmark word", META_WORDS),
    ("owner/use/contents word", OWNER_WORDS),
)

_TOKEN = re.compile(r"[a-z]+(?:-[a-z]+)*")


def head_noun(composition: Composition) -> HeadNoun:
    """The fixed head noun of a composition (its first, category attribute)."""
    try:
        return HEAD_NOUNS[composition.head]
    except KeyError:
        raise ValueError(
            f"Composition {composition.name!r} has head attribute {composition.head!r}, which is not a category; "
            "the first attribute of a composition must be a fine or super category."
        ) from None


def _phrase_pattern(phrase: str) -> re.Pattern[str]:
    return re.compile(r"(?<![\w-])" + re.escape(phrase.lower()) + r"(?![\w-])")


def _variants(phrase: str) -> tuple[str, ...]:
    """Both agreements of a phrase with ``{be}``."""
    if "{be}" in phrase:
        return (phrase.replace("{be}", "is"), phrase.replace("{be}", "are"))
    return (phrase,)


def _contains(text_lower: str, phrase: str) -> bool:
    return any(_phrase_pattern(v).search(text_lower) for v in _variants(phrase))


def check_query_form(text: str, composition: Composition, kind: QueryKind | None = None) -> list[str]:
    """Check one request against the paper's paraphrase rules; return the list of problems (empty when it passes).

    Rules: the head noun verbatim; no banned, colour, room/location, construction, comparative, annotation or
    owner/use words outside the head noun; every required property expressed by one of its surface forms; no
    surface form of a property the composition does not require; the metal note (``mat_metal`` without
    ``metallic`` never says "metallic"/"metal-like"; ``metallic`` without ``mat_metal`` never says "metal");
    ends with "." or "?"; no doubled spaces. With ``kind``, a direct request must state every property with a
    direct form and an indirect request must contain at least one indirect paraphrase.
    """
    problems: list[str] = []
    lower = text.lower()
    noun = head_noun(composition).text
    noun_pat = _phrase_pattern(noun)
    if not noun_pat.search(lower):
        problems.append(f"head noun {noun!r} missing")
    rest = noun_pat.sub(" ", lower)
    for word in _TOKEN.findall(rest):
        for parts in {word, *word.split("-")}:
            for label, words in _WORD_LISTS:
                if parts in words:
                    problems.append(f"{label} {parts!r} outside the head noun")
    props = composition.properties
    for attr in props:
        forms = SURFACE_FORMS[attr]
        if not any(_contains(rest, p) for p in forms.all_phrases()):
            problems.append(f"required property {attr!r} not expressed")
        elif kind == "direct" and not any(_contains(rest, p) for p in forms.direct_phrases()):
            problems.append(f"direct request states {attr!r} only indirectly")
    if kind == "indirect":
        if not props:
            problems.append("a composition with no property (C1) has no indirect requests")
        elif not any(_contains(rest, p) for a in props for p in SURFACE_FORMS[a].indirect_phrases()):
            problems.append("indirect request paraphrases no property")
    for attr, forms in SURFACE_FORMS.items():
        if attr in props:
            continue
        for p in forms.all_phrases():
            if _contains(rest, p):
                problems.append(f"mentions {p!r} ({attr}), which the composition does not require")
    if "mat_metal" in props and "metallic" not in props and re.search(r"metallic|metal-like", rest):
        problems.append("mat_metal without metallic rendered as 'metallic' (metal note)")
    if "metallic" in props and "mat_metal" not in props and re.search(r"(?<![\w-])metal(?![\w-])", rest):
        problems.append("metallic without mat_metal rendered as the material 'metal' (metal note)")
    if not text.endswith((".", "?")):
        problems.append("request must end with '.' or '?'")
    if "  " in text or text != text.strip():
        problems.append("stray whitespace")
    return problems


# ---- generation ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class QueryForm:
    """One frozen query form.

    Attributes:
        query_id: ``"<composition>/q<NN>"``, NN = 00..09.
        composition: the composition name.
        text: the request.
        kind: ``"direct"`` or ``"indirect"``.
    """

    query_id: str
    composition: str
    text: str
    kind: QueryKind

    def to_json(self) -> dict[str, str]:
        return {"query_id": self.query_id, "text": self.text, "kind": self.kind}


def query_id(composition: str, index: int) -> str:
    """The id of form ``index`` (0-9) of ``composition``."""
    return f"{composition}/q{index:02d}"


_ADJ_ORDER: Final[dict[str, int]] = {
    "size": 0,
    "roughness": 1,
    "metallicity": 1,
    "articulatability": 2,
    "material": 3,
}


_POST_ORDER: Final[dict[str, int]] = {"of": 0, "on": 0, "modest": 0, "with": 1, "that": 2, "whose": 2}


def _noun_phrases(noun: HeadNoun, adjs: list[str], posts: list[str]) -> tuple[str, str, str]:
    """(definite NP, indefinite NP, be) for the noun with the given modifiers."""
    be = "are" if noun.kind == "plural" else "is"
    core = " ".join([*adjs, noun.text])
    if posts:
        # "of ..." before "with ..." before "that/whose ..."; "and" only between two phrases of the same shape
        ordered = sorted(posts, key=lambda p: _POST_ORDER.get(p.split()[0], 1))
        tail = ordered[0]
        for prev, nxt in itertools.pairwise(ordered):
            tail += (" and " if prev.split()[0] == nxt.split()[0] else " ") + nxt
        core = f"{core} {tail}"
    core = core.replace("{be}", be)
    if noun.kind == "mass":
        indef = f"a piece of {core}"
    elif noun.kind == "plural":
        indef = f"some {core}"
    else:
        indef = ("an " if core[0] in "aeiou" else "a ") + core
    return f"the {core}", indef, be


def _render(template: str, noun: HeadNoun, adjs: list[str], posts: list[str]) -> str:
    the, a, be = _noun_phrases(noun, adjs, posts)
    return template.format(the=the, a=a, be=be)


def _pick(options: tuple[str, ...], k: int) -> str:
    return options[k % len(options)]


def _candidate(comp: Composition, t: int, offset: int, kind: QueryKind) -> str:
    """Candidate number ``t`` of the deterministic sequence for ``comp`` and ``kind``."""
    noun = head_noun(comp)
    template = TEMPLATES[(offset + t) % len(TEMPLATES)]
    props = sorted(comp.properties, key=lambda a: _ADJ_ORDER[FAMILY_OF[a]])
    n = len(props)
    if n == 0:
        return _render(template, noun, [], [])
    adjs: list[str] = []
    posts: list[str] = []
    if kind == "direct":
        # which property (if any) goes after the noun: alternate none / last / first ...
        mode = t % (n + 1)
        v = t // (n + 1)  # surface variant index
        post_idx = None if mode == 0 else mode - 1
        for j, attr in enumerate(props):
            f = SURFACE_FORMS[attr]
            if j == post_idx:
                posts.append(_pick(f.post, v + j))
            else:
                adjs.append(_pick(f.adj, v + j))
    else:
        # which properties are paraphrased: one at a time, then (n > 1) all of them
        modes = [[j] for j in range(n)] + ([list(range(n))] if n > 1 else [])
        para = set(modes[t % len(modes)])
        v = t // len(modes)
        for j, attr in enumerate(props):
            f = SURFACE_FORMS[attr]
            if j in para:
                ind = f.ind_post + f.ind_adj
                choice = _pick(ind, v + j)
                (adjs if choice in f.ind_adj else posts).append(choice)
            else:
                adjs.append(_pick(f.adj, v + j))
    return _render(template, noun, adjs, posts)


def generate_query_forms(composition: Composition) -> list[QueryForm]:
    """The 10 frozen forms of one composition (direct first, then indirect), deterministic.

    Candidates come from a fixed sequence over templates and surface forms (offset by a CRC32 of the name, so
    compositions do not all share one template order); a candidate is kept when it is new and passes
    :func:`check_query_form`.
    """
    try:
        n_direct, n_indirect = FORMS_PER_CLASS[composition.cls]
    except KeyError:
        raise ValueError(
            f"Unknown composition class {composition.cls!r}; allowed: {sorted(FORMS_PER_CLASS)}."
        ) from None
    offset = zlib.crc32(composition.name.encode("utf-8")) % len(TEMPLATES)
    texts: list[tuple[str, QueryKind]] = []
    seen: set[str] = set()
    for kind, wanted in (("direct", n_direct), ("indirect", n_indirect)):
        got = 0
        for t in range(400):
            if got == wanted:
                break
            text = _candidate(composition, t, offset, kind)  # type: ignore[arg-type]
            text = text[0].upper() + text[1:]
            if text in seen:
                continue
            problems = check_query_form(text, composition, kind)  # type: ignore[arg-type]
            if problems:
                logger.debug("rejected %r for %s: %s", text, composition.name, problems)
                continue
            seen.add(text)
            texts.append((text, kind))  # type: ignore[arg-type]
            got += 1
        if got < wanted:
            raise RuntimeError(
                f"The template paraphraser produced only {got} of {wanted} {kind} forms for {composition.name!r}; "
                "add surface forms or templates in frame_retrieval.protocol.paraphrase."
            )
    return [
        QueryForm(query_id=query_id(composition.name, i), composition=composition.name, text=tx, kind=k)
        for i, (tx, k) in enumerate(texts)
    ]


def generate_all_query_forms(compositions: tuple[Composition, ...] = COMPOSITIONS) -> dict[str, list[QueryForm]]:
    """composition name -> its 10 frozen forms, in composition order (600 forms for the paper's 60)."""
    return {c.name: generate_query_forms(c) for c in compositions}


__all__ = [
    "FORMS_PER_CLASS",
    "HEAD_NOUNS",
    "N_FORMS",
    "SURFACE_FORMS",
    "TEMPLATES",
    "HeadNoun",
    "QueryForm",
    "QueryKind",
    "SurfaceForms",
    "check_query_form",
    "generate_all_query_forms",
    "generate_query_forms",
    "head_noun",
    "query_id",
]

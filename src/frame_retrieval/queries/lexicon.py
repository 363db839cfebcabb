"""The ``lexicon`` decomposer: deterministic, offline, numpy-free phrase matching onto the vocabulary.

Pipeline for one query (all pure Python; a typical query takes a few tens of microseconds):

1. **Normalise and tokenise**: lower case, accents stripped, contractions expanded ("isn't" -> "is not"),
   hyphens and slashes split ("non-wooden" -> "non wooden", "metal/wood" -> "metal or wood"), "-ish" split off
   ("smallish" -> "small ish"); words and clause punctuation are the tokens.
2. **Longest-match phrase matching** against one table (:mod:`frame_retrieval.queries.lexicon_data`): attribute
   phrases ("crafted from timber" is "timber" -> ``mat_wood``; "with a reflective sheen" -> ``roughness_glossy``),
   hedges, negations, spatial prepositions, "with"/"for" words, boundaries, coordinators and null phrases.
3. **Noun checks**: "?nouns" count only at the end of a noun phrase ("a light" vs "a light grey chair");
   a category noun right before a part noun is a modifier ("chair cushion"); "a little" hedges a following property
   and otherwise means small.
4. **Scopes**: after a spatial preposition every attribute is a location and is dropped ("the lamp on the table",
   "in the kitchen"), except "in" + property ("a sofa in leather"); after "with"/"for"/"without", concrete nouns
   are parts or purposes and are dropped ("a shelf for plants"), while properties stay ("with a metal frame").
   Where a location phrase ends (:func:`_apply_scopes`): after a motion verb, a particle before the goal is not a
   location ("walk *over* to the chair") and a path passed on the way ends at the goal ("walk past the bed *to*
   the chair"); a location phrase that opens its sentence ends at "there", "it", a copula or a verb ("in the
   corner *there* is a chair"); any location phrase ends at a copula ("the chair next to the table *is* wooden").
   "than" opens one too ("taller than the table": the table is an anchor).
5. **Markers**: a hedge lowers the weight of what it governs (the next property, with coordinated properties;
   or, placed after, the property before it), a negation turns what it governs into an exclusion. The head noun
   stays required: "preferably a wooden table" hedges ``mat_wood`` only.
6. **Objects outside the vocabulary and function phrases**: an out-of-vocabulary object noun ("vase", "fridge",
   "tv") at the head of the target's noun phrase is reported; a function phrase ("to sit on", "to lie down on",
   "to store things in") is the category of an unnamed object ("something wooden to sit on") and is dropped when
   its sentence names an object ("a rug to sit on").
7. **Sentences**: in a description of several sentences the first sentence that names an object names the
   target; a later sentence whose subject is another object ("a chair is in front of it") is about an anchor and
   adds nothing; one whose subject is "it"/"this (X)" or the target's category again adds properties only.
8. **Assembly**: "X or Y" between categories becomes their common super category ("a chair or a stool" ->
   ``super_seating_furniture``), otherwise each alternative gets 0.5; a fine category makes its own super category
   redundant (dropped); a default material ("upholstered" -> fabric) yields to a stated one; a negated roughness
   value means the other one ("not shiny" -> ``roughness_matte``), because the family is the matte/glossy pair.

A fine category implies nothing else; room, location and colour words add nothing; a query with no recognised
attribute gets empty weights and the note ``"no recognised attribute"``. Words outside the vocabulary (object
nouns heading the target, material words not said of a location or an anchor) are listed in ``unknown`` and the
note; when the object asked for has no category but other attributes remain ("a ceramic vase"), the note starts
with :data:`NOTE_TARGET_UNKNOWN` and names what is ranked instead.
"""

from __future__ import annotations

import itertools
import re
import unicodedata
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final

from frame_retrieval.queries import lexicon_data as D
from frame_retrieval.queries.base import NOTE_NOTHING_RECOGNISED, NOTE_ONLY_EXCLUSIONS, Decomposition
from frame_retrieval.vocab import ATTRIBUTE_INDEX, FAMILY_OF, FINE_TO_SUPER

#: first words of the note when the object asked for has no category in the vocabulary ("a ceramic vase")
NOTE_TARGET_UNKNOWN: Final[str] = "the object asked for is not in the vocabulary"

# ---------------------------------------------------------------------------------------------------------------
# the phrase table
# ---------------------------------------------------------------------------------------------------------------
_CATEGORY_FAMILIES: Final[frozenset[str]] = frozenset({"fine_category", "super_category"})
_ROUGHNESS_ANTONYM: Final[dict[str, str]] = {"roughness_glossy": "roughness_matte", "roughness_matte": "roughness_glossy"}


@dataclass(frozen=True, slots=True)
class _Entry:
    """One phrase of the table. ``kind`` is one of attr, hedge, hedge_prop, neg, loc, with, for, boundary,
    comma, rel, coord, null, oov (an object noun outside the vocabulary)."""

    kind: str
    attrs: tuple[str, ...] = ()
    weight: float = 1.0
    direction: str = "pre"  # hedges: "both" | "post"; negations: "pre" | "post"
    noun: bool = False  # concrete object noun
    noun_pos: bool = False  # only a noun at the end of a noun phrase
    default: bool = False  # yields to another stated material
    fallback: str | None = None  # hedge_prop: the attribute it means when no property follows
    opens_with: bool = False  # negations like "without": nouns after them are parts
    func: bool = False  # a function phrase ("to sit on"): a category only when the query names no object


def _plural(phrase: str) -> str:
    words = phrase.split()
    w = words[-1]
    if w.endswith("f") and not w.endswith("ff"):
        p = w[:-1] + "ves"
    elif w.endswith("y") and len(w) > 1 and w[-2] not in "aeiou":
        p = w[:-1] + "ies"
    elif w.endswith(("s", "x", "z", "ch", "sh")):
        p = w + "es"
    else:
        p = w + "s"
    return " ".join([*words[:-1], p])


def _build_table() -> dict[tuple[str, ...], _Entry]:
    table: dict[tuple[str, ...], _Entry] = {}

    def put(phrase: str, entry: _Entry, *, override: bool = False) -> None:
        key = tuple(phrase.split())
        if not key:
            return
        if key in table and not override:
            old = table[key]
            if old.kind == "attr" and entry.kind == "attr" and old.attrs != entry.attrs:
                # one phrase, several attributes would be ambiguous: keep the first, loudly, at build time
                raise ValueError(f"lexicon phrase {phrase!r} listed for {old.attrs} and {entry.attrs}")
            return
        table[key] = entry

    for attr, phrases in D.ATTRIBUTE_PHRASES.items():
        if attr not in ATTRIBUTE_INDEX:
            raise ValueError(f"lexicon lists unknown attribute {attr!r}")
        for raw in phrases:
            noun = raw.startswith(("!", "?"))
            noun_pos = raw.startswith("?")
            default = raw.startswith("~")
            body = raw.lstrip("!?~")
            singular, has_plural, plural = body.partition("|")
            entry = _Entry("attr", attrs=(attr,), noun=noun, noun_pos=noun_pos, default=default)
            put(singular, entry)
            if noun:
                if has_plural:
                    if plural:
                        put(plural, entry)
                else:
                    put(_plural(singular), _Entry("attr", attrs=(attr,), noun=True, noun_pos=False))
    for attr, phrases in D.FUNCTION_PHRASES.items():
        if attr not in ATTRIBUTE_INDEX:
            raise ValueError(f"lexicon lists unknown attribute {attr!r}")
        for raw in phrases:
            put(raw, _Entry("attr", attrs=(attr,), noun=True, func=True))
    for raw in D.OOV_NOUNS:
        singular, has_plural, plural = raw.partition("|")
        for form in (singular, plural if has_plural else _plural(singular)):
            if tuple(form.split()) in table:
                # an out-of-vocabulary noun must not shadow a phrase of the vocabulary: fail at build time
                raise ValueError(f"lexicon OOV noun {form!r} is already a phrase of the table")
            put(form, _Entry("oov"))
    for p, w in D.HEDGES_BOTH.items():
        put(p, _Entry("hedge", weight=w, direction="both"))
    for p, w in D.HEDGES_POST.items():
        put(p, _Entry("hedge", weight=w, direction="post"))
    for p, (w, fb) in D.HEDGES_BEFORE_PROPERTY.items():
        put(p, _Entry("hedge_prop", weight=w, fallback=fb))
    for p in D.NEGATIONS_PRE:
        put(p, _Entry("neg", direction="pre", opens_with=p in D.NEGATIONS_WITH_SCOPE))
    for p in D.NEGATIONS_POST:
        put(p, _Entry("neg", direction="post"))
    for p in D.NULL_PHRASES:
        put(p, _Entry("null"), override=True)
    for p in D.LOCATION_PREPS:
        put(p, _Entry("loc"))
    for p in D.WITH_WORDS:
        put(p, _Entry("with"))
    for p in D.FOR_WORDS:
        put(p, _Entry("for"))
    for p in D.BOUNDARIES:
        put(p, _Entry("boundary"))
    put(",", _Entry("comma"))
    for p in D.RELATIVES:
        put(p, _Entry("rel"))
    for p in D.COORDINATORS:
        put(p, _Entry("coord"))
    return table


_TABLE: Final[dict[tuple[str, ...], _Entry]] = _build_table()
_MAX_LEN: Final[int] = max(len(k) for k in _TABLE)
#: first token -> longest phrase starting with it (bounds the longest-match loop)
_MAX_LEN_BY_FIRST: Final[dict[str, int]] = {}
for _k in _TABLE:
    _MAX_LEN_BY_FIRST[_k[0]] = max(_MAX_LEN_BY_FIRST.get(_k[0], 0), len(_k))
_SINGLE_ADJ: Final[frozenset[str]] = frozenset(
    k[0] for k, e in _TABLE.items() if len(k) == 1 and e.kind == "attr" and not e.noun
)

# ---------------------------------------------------------------------------------------------------------------
# tokenisation
# ---------------------------------------------------------------------------------------------------------------
_TOKEN_RE: Final[re.Pattern[str]] = re.compile(r"[a-z0-9]+|[,;.!?:()]")
_CONTRACTIONS: Final[tuple[tuple[str, str], ...]] = (
    ("n't", " not"), ("'re", " are"), ("'m", " am"), ("'ll", " will"), ("'ve", " have"), ("'d", " would"),
    ("'s", ""), ("'", ""),
)


def _ish_split(tok: str) -> list[str]:
    """``"smallish"`` -> ``["small", "ish"]`` when the stem is a one-word property; else ``[tok]``."""
    if len(tok) > 5 and tok.endswith("ish") and (tok,) not in _TABLE:
        stem = tok[:-3]
        for cand in (stem, stem + "e", stem[:-1] if len(stem) > 2 and stem[-1] == stem[-2] else ""):
            if cand in _SINGLE_ADJ:
                return [cand, "ish"]
    return [tok]


def tokenize(text: str) -> list[str]:
    """Normalised tokens of a query: lower-case words and clause punctuation (``,;.!?:()``)."""
    s = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii").lower()
    s = s.replace("\u2019", "'")
    for a, b in _CONTRACTIONS:
        s = s.replace(a, b)
    s = s.replace("/", " or ").replace("&", " and ").replace("-", " ").replace("_", " ")
    out: list[str] = []
    for tok in _TOKEN_RE.findall(s):
        out.extend(_ish_split(tok))
    return out


# ---------------------------------------------------------------------------------------------------------------
# matching and resolution
# ---------------------------------------------------------------------------------------------------------------
@dataclass(slots=True)
class _Item:
    kind: str  # attr, hedge, hedge_prop, neg, loc, with, for, boundary, comma, rel, coord, null, word, filler
    text: str
    entry: _Entry | None = None
    attrs: tuple[str, ...] = ()
    weight: float = 1.0
    negated: bool = False
    dropped: bool = False
    targets: list[int] = field(default_factory=list)
    scope: str | None = None  # the scope the item lies in: loc, with, for, or anchor (an anchor's sentence)
    oov: bool = False  # an out-of-vocabulary object noun at the head of the target's noun phrase

    @property
    def is_attr(self) -> bool:
        return self.kind == "attr" and not self.dropped

    @property
    def is_category(self) -> bool:
        return bool(self.attrs) and FAMILY_OF[self.attrs[0]] in _CATEGORY_FAMILIES

    @property
    def is_property(self) -> bool:
        return self.is_attr and not self.is_category


_SENTENCE_ENDS: Final[frozenset[str]] = frozenset({".", "!", "?"})
_HAS_OOV: Final[int] = 1  # a query with an out-of-vocabulary noun
_HAS_FUNC: Final[int] = 2  # a query with a function phrase


def _match(tokens: list[str]) -> tuple[list[_Item], list[int], int]:
    """Longest-match items of ``tokens``, the indices of the sentence ends among them, and the flags
    ``_HAS_OOV | _HAS_FUNC`` of the rules only some queries need (so the usual query skips them)."""
    items: list[_Item] = []
    ends: list[int] = []
    flags = 0
    i, n = 0, len(tokens)
    while i < n:
        limit = min(_MAX_LEN_BY_FIRST.get(tokens[i], 0), n - i)
        for length in range(limit, 0, -1):
            key = tuple(tokens[i : i + length])
            entry = _TABLE.get(key)
            if entry is not None:
                kind = entry.kind
                if kind == "oov":
                    kind = "word"  # an out-of-vocabulary noun is a plain word to every rule; only the report names it
                    flags |= _HAS_OOV
                elif kind == "boundary" and key[0] in _SENTENCE_ENDS:
                    ends.append(len(items))
                elif entry.func:
                    flags |= _HAS_FUNC
                items.append(_Item(kind, " ".join(key), entry=entry, attrs=entry.attrs))
                i += length
                break
        else:
            tok = tokens[i]
            items.append(_Item("filler" if tok in D.FILLERS else "word", tok))
            i += 1
    return items, ends, flags


def _resolve_nouns(items: list[_Item]) -> None:
    """Noun-position checks, compound modifiers, and "a little"/"kind of" before a property."""
    n = len(items)
    for i, it in enumerate(items):
        nxt = items[i + 1] if i + 1 < n else None
        if it.kind == "attr" and it.entry is not None:
            if it.entry.noun_pos and nxt is not None and nxt.kind not in ("boundary", "comma", "neg", "hedge"):
                first = nxt.text.split()[0]
                if first not in D.NOUN_FOLLOWERS:
                    it.kind = "word"  # an adjective or modifier here ("light grey", "tap water")
                    continue
            if it.entry.noun and nxt is not None and nxt.text.split()[0] in D.COMPOUND_HEADS:
                it.kind = "word"  # "chair cushion", "plant stand": the category noun is a modifier
        elif it.kind == "hedge_prop" and it.entry is not None:
            if nxt is not None and nxt.kind == "attr" and not nxt.is_category:
                it.kind = "hedge"
            elif it.entry.fallback is not None:
                it.kind, it.attrs = "attr", (it.entry.fallback,)
            else:
                it.kind = "filler"


def _apply_scopes(items: list[_Item]) -> None:
    """Drop location attributes and nouns inside "with"/"for" phrases; record each item's scope.

    Three sentence rules refine where a location phrase ends:

    * **motion goal**: after a motion verb ("walk", "head", "go", ...) a particle before "to" is not a location
      ("walk *over* to the chair", "head *back over* to the lamp"), and a path passed on the way ends at the goal
      ("walk past the bed *to* the chair", "go around the sofa *to* the lamp"). When the verb has an object
      ("move *the lamp* over to the table", "bring the chair to the sofa"), the object is the target and the goal
      is a destination, a location. A goal followed by "and find/get/look for ..." another object is a waypoint
      ("walk to the bed and find the lamp": the bed is an anchor);
    * **leading locative**: a location phrase that opens its sentence, before any attribute, names an anchor or a
      region and ends at "there", "it", a copula or a verb ("in the corner *there* is a chair", "next to the bed
      *stands* a lamp");
    * **copula**: any location phrase ends at "is"/"are" ("the chair next to the table *is* wooden").
    """
    scope: str | None = None
    leading = False  # the open location phrase began its sentence, before any attribute
    path = False  # the open location phrase is a path passed on the way to a motion goal
    seen_attr = False  # an attribute (live or dropped) since the sentence began
    motion = 0  # 0: no motion verb in this sentence; 1: a motion verb, goal not reached; 2: goal reached;
    # 3: the motion verb has an object ("move the lamp ..."), so its goal is a destination
    goal_start = -1  # index of the goal word of an intransitive motion ("walk to ..."), while it can be a waypoint
    waypoints: list[tuple[int, int]] = []  # (goal word, the "and" before a search verb)
    prev_content: _Item | None = None
    for i, it in enumerate(items):
        k, text = it.kind, it.text
        if k in ("boundary", "comma", "rel"):
            scope = None
            if k == "boundary":
                seen_attr, motion, goal_start = False, 0, -1
        elif motion and text in D.GOAL_WORDS:
            if motion == 1:
                goal_start = i
                if scope == "loc" and path:
                    scope = None  # "walk past the bed to the chair": the goal is the target
            elif motion == 3 and scope is None:
                scope, leading, path = "loc", False, False  # "move the lamp to the table": a destination
            motion = 2
        elif goal_start >= 0 and text in D.THEN_WORDS and _next_is_search(items, i):
            waypoints.append((goal_start, i))  # "walk to the bed and find ...": a new clause looks for the target
            scope, goal_start = None, -1
        elif motion == 0 and k in ("word", "filler") and text in D.MOTION_VERBS:
            motion = 1
        elif motion == 1 and text in D.MOTION_PARTICLES and _ends_particle(items, i):
            it.kind = "filler"  # "walk over to the chair": the verb's particle, not a location
        elif motion == 1 and scope is None and (k == "loc" or text in D.PATH_PREPS):
            it.kind, scope, path, leading = "loc", "loc", True, False  # a path on the way to the goal
        elif scope == "loc" and (text in D.COPULAS or (leading and text in D.LEADING_LOC_ENDS)):
            scope = None  # "in the corner there is a chair", "the chair next to the bed is wooden"
        elif k == "loc":
            if it.text in D.PROPERTY_PREPS and _introduces_property(items, i):
                it.kind = "filler"  # "in leather", "in a matte finish"
            else:
                if scope != "loc":
                    leading, path = not seen_attr, False
                scope = "loc"
        elif k == "with" or (k == "neg" and it.entry is not None and it.entry.opens_with):
            if scope != "loc":
                scope = "with"
        elif k == "for":
            if prev_content is not None and prev_content.kind == "attr" and scope != "loc":
                scope = "for"
            else:
                it.kind = "filler"
        elif k == "attr":
            seen_attr = True
            if motion == 1 and scope is None:
                motion = 3  # the verb's object: "move the lamp over to the table"
            if scope == "loc":
                it.dropped = True
            elif scope in ("with", "for") and it.entry is not None and it.entry.noun:
                if scope == "with" and it.attrs == ("cat_mirror",):
                    it.attrs = ("mat_mirror",)  # "a wardrobe with a mirror" names a mirror part
                else:
                    it.dropped = True
        it.scope = scope
        if it.kind != "filler":
            prev_content = it
    _drop_waypoints(items, waypoints)


def _drop_waypoints(items: list[_Item], waypoints: list[tuple[int, int]]) -> None:
    """Drop the attributes of each motion goal ``(goal word, "and")`` that is a waypoint: the goal is one only when
    the search after "and" names an object of its own ("walk to the bed and find the lamp"; "... and open it" does
    not)."""
    for a, b in waypoints:
        j = b + 1
        while j < len(items) and not (items[j].kind == "boundary" and items[j].text in _SENTENCE_ENDS):
            x = items[j]
            if (x.is_attr and x.is_category) or (x.entry is not None and x.entry.kind == "oov" and x.scope is None):
                for m in range(a, b):
                    if items[m].kind == "attr":
                        items[m].dropped, items[m].scope = True, "loc"
                break
            j += 1


_SEARCH_SKIP: Final[frozenset[str]] = D.THEN_WORDS | D.SEARCH_FILLERS


def _next_is_search(items: list[_Item], i: int) -> bool:
    """True when a search verb ("find", "get", "look for", ...) follows ``i``, after a few empty words."""
    j = i + 1
    while j < len(items) and j <= i + 3 and items[j].text in _SEARCH_SKIP:
        j += 1
    return j < len(items) and items[j].text in D.SEARCH_VERBS


def _ends_particle(items: list[_Item], i: int) -> bool:
    """True when the particle at ``i`` (after other particles) meets a goal word, "and", "there" or the end."""
    j = i + 1
    while j < len(items) and items[j].text in D.MOTION_PARTICLES:
        j += 1
    return j >= len(items) or items[j].text in D.GOAL_WORDS or items[j].text in D.PARTICLE_ENDS


def _introduces_property(items: list[_Item], i: int) -> bool:
    """``in`` + (no determiner | a/an) + up to two other words + property, not followed by a room word: a property
    ("in leather", "in a soft grey fabric", "in tanned hide"), not a location ("in the kitchen")."""
    j = i + 1
    if j < len(items) and items[j].text in ("a", "an"):
        j += 1
    skipped = 0
    while j < len(items) and items[j].kind == "word" and skipped < 2:
        j += 1
        skipped += 1
    if j >= len(items) or items[j].kind != "attr" or items[j].is_category:
        return False
    k = j + 1
    while k < len(items) and items[k].kind == "attr" and not items[k].is_category:
        k += 1
    return not (k < len(items) and items[k].text.split()[0] in D.ROOM_WORDS)


_STOP_KINDS: Final[frozenset[str]] = frozenset({"boundary", "hedge", "neg", "loc", "with", "for", "hedge_prop"})
_MAX_SKIP: Final[int] = 5


def _forward_target(items: list[_Item], i: int) -> int | None:
    """Index of the first live attribute after marker ``i`` (skipping a few empty words), else None."""
    skipped = 0
    j = i + 1
    while j < len(items):
        it = items[j]
        if it.is_attr:
            return j
        if it.kind == "attr":  # dropped: a location/part word
            return None
        if it.kind in _STOP_KINDS or (it.kind == "comma" and j > i + 1):
            return None
        if it.kind in ("word", "rel", "coord"):
            skipped += 1
            if skipped > _MAX_SKIP:
                return None
        j += 1
    return None


def _bridged(items: list[_Item], a: int, b: int) -> bool:
    """True when only commas/coordinators lie strictly between ``a`` and ``b``."""
    return all(items[k].kind in ("comma", "coord") for k in range(a + 1, b))


def _extend(items: list[_Item], start: int, step: int) -> list[int]:
    """Coordinated properties from ``start`` onward (``step`` = +1 forward, -1 backward)."""
    out = [start]
    j = start + step
    while 0 <= j < len(items):
        it = items[j]
        if it.is_property and _bridged(items, min(out[-1], j), max(out[-1], j)):
            out.append(j)
        elif it.kind not in ("comma", "coord"):
            break
        j += step
    return out


def _backward_target(items: list[_Item], i: int, adjacent: bool) -> list[int]:
    j = i - 1
    if j >= 0 and items[j].kind == "comma":
        j -= 1
    skipped = 0
    while j >= 0:
        it = items[j]
        if it.is_attr:
            break
        if adjacent or it.kind in _STOP_KINDS or it.kind == "comma" or it.kind == "attr":
            return []
        skipped += 1
        if skipped > 3:
            return []
        j -= 1
    if j < 0:
        return []
    if not items[j].is_category:
        return _extend(items, j, -1)
    # a category: govern the properties that modify it ("a wooden table if possible")
    k = j - 1
    if k >= 0 and items[k].is_property:
        return _extend(items, k, -1)
    return [j]


def _apply_markers(items: list[_Item]) -> None:
    n = len(items)
    for i, it in enumerate(items):
        if it.kind == "neg" and it.entry is not None:
            if it.entry.direction == "post":
                targets = _backward_target(items, i, adjacent=True)
            else:
                t = _forward_target(items, i)
                targets = [] if t is None else ([t] if items[t].is_category else _extend(items, t, +1))
            it.targets = targets
        elif it.kind == "hedge" and it.entry is not None:
            targets = []
            if it.entry.direction != "post":
                # a hedge right before a negation hedges the negation ("preferably not metal")
                j = i + 1
                while j < n and items[j].kind == "filler":
                    j += 1
                if j < n and items[j].kind == "neg":
                    items[j].weight = min(items[j].weight, it.entry.weight)
                    continue
                t = _forward_target(items, i)
                if t is not None:
                    targets = [t] if items[t].is_category else _extend(items, t, +1)
            if not targets:
                targets = _backward_target(items, i, adjacent=it.text == "ish")
            it.targets = targets
    # apply: hedges lower weights, negations mark exclusions (carrying a hedged negation's weight)
    for it in items:
        if it.kind == "hedge" and it.entry is not None:
            for t in it.targets:
                items[t].weight = min(items[t].weight, it.entry.weight)
    for it in items:
        if it.kind == "neg":
            for t in it.targets:
                items[t].negated = True
                items[t].weight = min(items[t].weight, it.weight)


def _sentences(items: list[_Item], ends: list[int]) -> list[range]:
    """Index ranges of the sentences (``ends``: the indices of ``.``, ``!``, ``?``) that hold more than punctuation
    and fillers."""
    if not ends or ends == [len(items) - 1]:
        return [range(ends[0] if ends else len(items))]  # one sentence (the usual query): no filtering needed
    spans: list[range] = []
    start = 0
    for i in ends:
        spans.append(range(start, i))
        start = i + 1
    spans.append(range(start, len(items)))
    return [r for r in spans if any(items[j].kind not in ("boundary", "comma", "filler", "null") for j in r)]


def _mark_oov(items: list[_Item]) -> None:
    """Mark out-of-vocabulary object nouns that head the target's noun phrase: outside location, "with" and
    "for" phrases, and at the end of their noun phrase ("a ceramic vase", not "a tv cabinet" or "a tv stand")."""
    n = len(items)
    for i, it in enumerate(items):
        if it.kind != "word" or it.entry is None or it.entry.kind != "oov" or it.scope is not None:
            continue
        nxt = items[i + 1] if i + 1 < n else None
        it.oov = nxt is None or not (nxt.kind == "word" or (nxt.kind == "attr" and nxt.is_category and not _is_func(nxt)))


def _resolve_functions(items: list[_Item], sentences: list[range]) -> None:
    """A function phrase ("to sit on") is the category of an unnamed object ("something wooden to sit on"); when
    its sentence names the object (a category or an out-of-vocabulary noun: "a rug to sit on"), it is dropped."""
    for r in sentences:
        funcs = [j for j in r if items[j].is_attr and _is_func(items[j])]
        if funcs and any(
            items[j].oov or (items[j].is_attr and items[j].is_category and j not in funcs) for j in r
        ):
            for j in funcs:
                items[j].dropped = True


def _is_func(it: _Item) -> bool:
    return it.entry is not None and it.entry.func


def _related(a: str, b: str) -> bool:
    """Two categories that can name one object: equal, fine and its super, or two fines of one super."""
    sa, sb = _super_of(a), _super_of(b)
    return a == b or sa == b or sb == a or (sa is not None and sa == sb)


def _apply_sentences(items: list[_Item], sentences: list[range]) -> None:
    """Multi-sentence descriptions: the first sentence that names an object (a category or an out-of-vocabulary
    noun) names the target; each later sentence is about the target or about an anchor, by its subject (its first
    object mention outside a location phrase):

    * a reference ("it", "its", "this", "this table", "they"), a negated attribute ("not the sofa") or a definite
      mention of a related category ("the chair" when the target is a chair): about the target; its properties
      and exclusions are kept, its positive categories are dropped (the target's category is already stated:
      "this desk ... this table" is one object);
    * any other object ("a chair is in front of it", "the bed is large", "another chair"): an anchor; all of that
      sentence's attributes are dropped and its out-of-vocabulary words are not reported;
    * no subject at all (a fragment: "Preferably wooden."): about the target, kept.
    """
    if len(sentences) < 2:
        return
    target_idx = next(
        (k for k, r in enumerate(sentences) if any(items[j].oov or (items[j].is_attr and items[j].is_category) for j in r)),
        None,
    )
    if target_idx is None:
        return
    tr = sentences[target_idx]
    target_cats = [items[j].attrs[0] for j in tr if items[j].is_attr and items[j].is_category]
    target_nouns = {items[j].text for j in tr if items[j].oov}
    for r in sentences[target_idx + 1 :]:
        head: str | None = None
        for j in r:
            x = items[j]
            if x.scope is not None:
                continue  # "next to it", "with a chair": not the subject
            if (x.text in D.REFERENCES and x.kind in ("filler", "word")) or (x.is_attr and x.negated):
                head = "target"  # "it is ...", "this table ...", "not the sofa" (an exclusion for the target)
            elif x.oov or (x.is_attr and x.is_category):
                definite = not any(items[m].text in D.INDEFINITES for m in _determiners(items, j))
                same = (x.oov and x.text in target_nouns) or (
                    x.is_attr and any(_related(x.attrs[0], c) for c in target_cats)
                )
                head = "target" if definite and same else "anchor"
            else:
                continue
            break
        for j in r:
            x = items[j]
            if head == "anchor":
                x.scope, x.oov = "anchor", False
                if x.is_attr:
                    x.dropped = True
            elif x.is_attr and x.is_category and not x.negated:
                x.dropped = True


def _determiners(items: list[_Item], j: int) -> range:
    """Indices of the words before the noun at ``j`` back to the start of its noun phrase (properties, fillers,
    plain words; at most 4)."""
    k = j
    while k > 0 and j - k < 4 and (items[k - 1].kind in ("filler", "word") or items[k - 1].is_property):
        k -= 1
    return range(k, j)


def _or_groups(items: list[_Item], live: list[int]) -> list[list[int]]:
    """Chains of positive mentions joined by "or" (only commas, "or", "either" and articles between)."""
    groups: list[list[int]] = []
    cur: list[int] = []
    for a, b in itertools.pairwise(live):
        between = items[a + 1 : b]
        has_or = any(x.kind == "coord" and x.text == "or" for x in between)
        only = all(x.kind in ("comma", "coord") or x.text in ("a", "an", "the", "either", "one") for x in between)
        if has_or and only and not items[a].negated and not items[b].negated:
            if not cur:
                cur = [a]
            cur.append(b)
        elif cur:
            groups.append(cur)
            cur = []
    if cur:
        groups.append(cur)
    return groups


def _super_of(attr: str) -> str | None:
    if attr in FINE_TO_SUPER:
        return FINE_TO_SUPER[attr]
    return attr if FAMILY_OF[attr] == "super_category" else None


def _assemble(items: list[_Item], oov: list[str], oov_nouns: list[str], backend: str = "lexicon") -> Decomposition:
    live = [i for i, it in enumerate(items) if it.is_attr]
    notes: list[str] = []
    # "X or Y": a common super category, else each alternative weakly preferred
    replace: dict[int, tuple[str, ...]] = {}
    for group in _or_groups(items, live):
        attrs = [items[g].attrs[0] for g in group]
        supers = {_super_of(a) for a in attrs}
        if all(items[g].is_category for g in group) and len(supers) == 1 and None not in supers:
            sup = next(iter(supers)) or ""
            replace[group[0]] = (sup,)
            for g in group[1:]:
                replace[g] = ()
        else:
            for g in group:
                items[g].weight = min(items[g].weight, 0.5)
            notes.append(f"alternatives ({' or '.join(attrs)}) are weakly preferred")
    weights: dict[str, float] = {}
    exclusions: dict[str, float] = {}
    defaults: dict[str, float] = {}
    has_stated_material = False
    for i in live:
        it = items[i]
        for a in replace.get(i, it.attrs):
            if it.negated:
                if a in _ROUGHNESS_ANTONYM:  # "not shiny" states matte
                    b = _ROUGHNESS_ANTONYM[a]
                    weights[b] = max(weights.get(b, 0.0), it.weight)
                else:
                    exclusions[a] = max(exclusions.get(a, 0.0), it.weight)
            elif it.entry is not None and it.entry.default:
                defaults[a] = max(defaults.get(a, 0.0), it.weight)
            else:
                weights[a] = max(weights.get(a, 0.0), it.weight)
                if FAMILY_OF[a] == "material":
                    has_stated_material = True
    if not has_stated_material:
        for a, w in defaults.items():
            weights[a] = max(weights.get(a, 0.0), w)
    # a fine category makes its own super category redundant
    for a in list(weights):
        redundant = FINE_TO_SUPER.get(a)
        if redundant is not None and redundant in weights:
            del weights[redundant]
    for a in list(exclusions):
        if a in weights:
            del exclusions[a]
            notes.append(f"{a} is both asked for and excluded; kept as asked for")
    unknown = list(dict.fromkeys(oov))
    listed = unknown
    if weights and oov_nouns and not any(FAMILY_OF[a] in _CATEGORY_FAMILIES for a in weights):
        # "a ceramic vase": the object asked for has no category, so every ceramic thing would rank; say so first
        nouns = list(dict.fromkeys(oov_nouns))
        notes.insert(0, f"{NOTE_TARGET_UNKNOWN} ({', '.join(nouns)}): ranked by its other attributes only "
                        f"({', '.join(weights)})")
        listed = [u for u in unknown if u not in nouns]
    if listed:
        notes.append(f"not in the vocabulary: {', '.join(listed)}")
    if not weights:
        notes.insert(0, NOTE_ONLY_EXCLUSIONS if exclusions else NOTE_NOTHING_RECOGNISED)
    return Decomposition(
        weights=weights, exclusions=exclusions, unknown=unknown, note="; ".join(notes), backend=backend
    )


def _analyse(text: str) -> list[_Item]:
    """The matched items of ``text`` after every rule (the steps of the module docstring, in order)."""
    return _analyse_tokens(tokenize(text))


def _analyse_tokens(tokens: list[str]) -> list[_Item]:
    """:func:`_analyse` of already normalised tokens (the ``target`` decomposer rewrites them first)."""
    items, ends, flags = _match(tokens)
    _resolve_nouns(items)
    _apply_scopes(items)
    _apply_markers(items)
    if flags & _HAS_OOV:
        _mark_oov(items)
    sentences = _sentences(items, ends)
    if flags & _HAS_FUNC:
        _resolve_functions(items, sentences)
    _apply_sentences(items, sentences)
    return items


def lexicon_decompose(text: str) -> Decomposition:
    """Decompose one query with the embedded lexicon (see the module docstring for the rules)."""
    return _decomposition(_analyse(text))


def _decomposition(items: list[_Item], backend: str = "lexicon") -> Decomposition:
    """The :class:`Decomposition` of analysed items, with the words outside the vocabulary reported."""
    # words outside the vocabulary, in order: materials said of the target (not of a location or an anchor) and
    # object nouns heading the target
    oov: list[str] = []
    nouns: list[str] = []
    for it in items:
        if it.kind == "word":
            if it.oov:
                oov.append(it.text)
                nouns.append(it.text)
            elif it.text in D.OOV_MATERIAL_WORDS and it.scope not in ("loc", "anchor"):
                oov.append(it.text)
    return _assemble(items, oov, nouns, backend)


def explain(text: str) -> list[tuple[str, str, str]]:
    """Debugging aid: ``(phrase, kind, effect)`` for every matched phrase of ``text``."""
    items = _analyse(text)
    out = []
    for it in items:
        if it.kind == "attr":
            eff = ("dropped" if it.dropped else ("excluded" if it.negated else f"w={it.weight:g}")) + f" {'+'.join(it.attrs)}"
        elif it.oov:
            eff = "not in the vocabulary"
        else:
            eff = ", ".join(items[t].text for t in it.targets) if it.targets else ""
        out.append((it.text, it.kind, eff))
    return out


class LexiconDecomposer:
    """The embedded default decomposer (deterministic, offline, numpy-free)."""

    name = "lexicon"

    def decompose(self, text: str) -> Decomposition:
        """Decompose one query text."""
        return lexicon_decompose(text)

    def decompose_many(self, texts: Iterable[str]) -> list[Decomposition]:
        """Decompose several query texts, in order."""
        return [lexicon_decompose(t) for t in texts]


def phrase_count() -> int:
    """Number of phrases in the table (attribute phrases, plurals and function words)."""
    return len(_TABLE)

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
5. **Markers**: a hedge lowers the weight of what it governs (the next property, with coordinated properties;
   or, placed after, the property before it), a negation turns what it governs into an exclusion. The head noun
   stays required: "preferably a wooden table" hedges ``mat_wood`` only.
6. **Assembly**: "X or Y" between categories becomes their common super category ("a chair or a stool" ->
   ``super_seating_furniture``), otherwise each alternative gets 0.5; a fine category makes its own super category
   redundant (dropped); a default material ("upholstered" -> fabric) yields to a stated one; a negated roughness
   value means the other one ("not shiny" -> ``roughness_matte``), because the family is the matte/glossy pair.

A fine category implies nothing else; room, location and colour words add nothing; a query with no recognised
attribute gets empty weights and the note ``"no recognised attribute"``.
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

# ---------------------------------------------------------------------------------------------------------------
# the phrase table
# ---------------------------------------------------------------------------------------------------------------
_CATEGORY_FAMILIES: Final[frozenset[str]] = frozenset({"fine_category", "super_category"})
_ROUGHNESS_ANTONYM: Final[dict[str, str]] = {"roughness_glossy": "roughness_matte", "roughness_matte": "roughness_glossy"}


@dataclass(frozen=True, slots=True)
class _Entry:
    """One phrase of the table. ``kind`` is one of attr, hedge, hedge_prop, neg, loc, with, for, boundary,
    comma, rel, coord, null."""

    kind: str
    attrs: tuple[str, ...] = ()
    weight: float = 1.0
    direction: str = "pre"  # hedges: "both" | "post"; negations: "pre" | "post"
    noun: bool = False  # concrete object noun
    noun_pos: bool = False  # only a noun at the end of a noun phrase
    default: bool = False  # yields to another stated material
    fallback: str | None = None  # hedge_prop: the attribute it means when no property follows
    opens_with: bool = False  # negations like "without": nouns after them are parts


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

    @property
    def is_attr(self) -> bool:
        return self.kind == "attr" and not self.dropped

    @property
    def is_category(self) -> bool:
        return bool(self.attrs) and FAMILY_OF[self.attrs[0]] in _CATEGORY_FAMILIES

    @property
    def is_property(self) -> bool:
        return self.is_attr and not self.is_category


def _match(tokens: list[str]) -> list[_Item]:
    items: list[_Item] = []
    i, n = 0, len(tokens)
    while i < n:
        limit = min(_MAX_LEN_BY_FIRST.get(tokens[i], 0), n - i)
        for length in range(limit, 0, -1):
            key = tuple(tokens[i : i + length])
            entry = _TABLE.get(key)
            if entry is not None:
                items.append(_Item(entry.kind, " ".join(key), entry=entry, attrs=entry.attrs))
                i += length
                break
        else:
            tok = tokens[i]
            items.append(_Item("filler" if tok in D.FILLERS else "word", tok))
            i += 1
    return items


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
    """Drop location attributes and nouns inside "with"/"for" phrases."""
    scope: str | None = None
    prev_content: _Item | None = None
    for i, it in enumerate(items):
        k = it.kind
        if k in ("boundary", "comma", "rel"):
            scope = None
        elif k == "loc":
            if it.text in D.PROPERTY_PREPS and _introduces_property(items, i):
                it.kind = "filler"  # "in leather", "in a matte finish"
            else:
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
            if scope == "loc":
                it.dropped = True
            elif scope in ("with", "for") and it.entry is not None and it.entry.noun:
                if scope == "with" and it.attrs == ("cat_mirror",):
                    it.attrs = ("mat_mirror",)  # "a wardrobe with a mirror" names a mirror part
                else:
                    it.dropped = True
        if it.kind != "filler":
            prev_content = it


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


def _assemble(items: list[_Item], oov: list[str]) -> Decomposition:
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
    if oov:
        notes.append(f"not in the vocabulary: {', '.join(dict.fromkeys(oov))}")
    if not weights:
        notes.insert(0, NOTE_ONLY_EXCLUSIONS if exclusions else NOTE_NOTHING_RECOGNISED)
    return Decomposition(weights=weights, exclusions=exclusions, note="; ".join(notes), backend="lexicon")


def lexicon_decompose(text: str) -> Decomposition:
    """Decompose one query with the embedded lexicon (see the module docstring for the rules)."""
    tokens = tokenize(text)
    items = _match(tokens)
    _resolve_nouns(items)
    _apply_scopes(items)
    _apply_markers(items)
    oov = [it.text for it in items if it.kind == "word" and it.text in D.OOV_MATERIAL_WORDS]
    return _assemble(items, oov)


def explain(text: str) -> list[tuple[str, str, str]]:
    """Debugging aid: ``(phrase, kind, effect)`` for every matched phrase of ``text``."""
    items = _match(tokenize(text))
    _resolve_nouns(items)
    _apply_scopes(items)
    _apply_markers(items)
    out = []
    for it in items:
        if it.kind == "attr":
            eff = ("dropped" if it.dropped else ("excluded" if it.negated else f"w={it.weight:g}")) + f" {'+'.join(it.attrs)}"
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

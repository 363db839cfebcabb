"""The FRAME retrieval rule and ranked answers (numpy only).

score(o, q) = sum_a w_a s_a(o) / sum_a w_a   (section 4 of the paper).

Our extension, negation: each excluded attribute ``e`` with weight ``w_e`` adds ``w_e (1 - s_e(o))`` to the
numerator and ``w_e`` to the denominator. With no exclusion this is exactly the paper's rule.

Ranking is deterministic: score descending, ties broken by row index (the scene's object order). A top-k answer
selects the k best by partial selection (``argpartition``) and sorts only those (:func:`rank`).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from frame_retrieval.memory.model import Scene
    from frame_retrieval.probes.model import ProbeSet

logger = logging.getLogger(__name__)

NOTE_NOTHING_RECOGNISED = "no recognised attribute in the query: nothing ranked"
NOTE_NO_PROBE = "none of the query's attributes has a probe: nothing ranked"


class DecompositionLike(Protocol):
    """Anything with ``weights`` and ``exclusions`` mappings (attribute -> weight), e.g. ``queries.Decomposition``."""

    @property
    def weights(self) -> Mapping[str, float]: ...

    @property
    def exclusions(self) -> Mapping[str, float]: ...


@dataclass(frozen=True)
class RankedObject:
    """One ranked object: id, row in the scene, score and the per-attribute evidence ``{attr: s_a(o)}``."""

    object_id: str
    row: int
    score: float
    evidence: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        return {"object_id": self.object_id, "row": self.row, "score": self.score, "evidence": dict(self.evidence)}


@dataclass(frozen=True)
class Answer:
    """The ranked answer to one query on one scene.

    Attributes:
        ranked: objects best first (possibly truncated to top-k); empty when nothing could be ranked.
        weights: the attribute weights used (attributes with a probe and w > 0).
        exclusions: the excluded attributes used (our extension).
        dropped: query attributes without a probe (reported, not used).
        note: why the ranking is empty or what was dropped; "" when all went well.
        scene_id: the scene, when known.
    """

    ranked: list[RankedObject]
    weights: dict[str, float] = field(default_factory=dict)
    exclusions: dict[str, float] = field(default_factory=dict)
    dropped: list[str] = field(default_factory=list)
    note: str = ""
    scene_id: str | None = None

    @property
    def best(self) -> RankedObject | None:
        return self.ranked[0] if self.ranked else None

    def to_json(self) -> dict[str, Any]:
        return {
            "scene_id": self.scene_id,
            "weights": dict(self.weights),
            "exclusions": dict(self.exclusions),
            "dropped": list(self.dropped),
            "note": self.note,
            "ranked": [r.to_json() for r in self.ranked],
        }


def usable_terms(
    columns: Sequence[str], decomposition: DecompositionLike
) -> tuple[dict[str, float], dict[str, float], list[str]]:
    """Split a decomposition into (weights with a probe, exclusions with a probe, dropped attributes); w <= 0 ignored."""
    have = set(columns)
    weights: dict[str, float] = {}
    exclusions: dict[str, float] = {}
    dropped: list[str] = []
    for src, dst in ((decomposition.weights, weights), (decomposition.exclusions, exclusions)):
        for a, w in src.items():
            w = float(w)
            if not np.isfinite(w) or w <= 0:
                continue
            if a in have:
                dst[a] = w
            elif a not in dropped:
                dropped.append(a)
    return weights, exclusions, dropped


@functools.lru_cache(maxsize=64)
def _column_index(columns: tuple[str, ...]) -> dict[str, int]:
    """attribute -> column of a score matrix with these columns (kept: a service asks it per query)."""
    return {a: j for j, a in enumerate(columns)}


def score_objects(
    S: np.ndarray,
    columns: Sequence[str],
    decomposition: DecompositionLike,
    terms: tuple[dict[str, float], dict[str, float], list[str]] | None = None,
) -> np.ndarray:
    """score(o, q) for every object: ``[n_objects]`` float64.

    ``terms``: :func:`usable_terms` of ``columns`` and ``decomposition`` when the caller has them already.

    Args:
        S: ``[n_objects, len(columns)]`` probe scores in [0, 1].
        columns: the attribute of each column of ``S``.
        decomposition: weights (and exclusions) over the vocabulary; attributes not in ``columns`` are ignored.

    Raises:
        ValueError: when no attribute with a probe has a positive weight (nothing to score by).
    """
    S = np.asarray(S)
    if S.ndim != 2 or S.shape[1] != len(columns):
        raise ValueError(f"S must be [n_objects, {len(columns)}] (one column per attribute); got shape {S.shape}.")
    weights, exclusions, _ = terms if terms is not None else usable_terms(columns, decomposition)
    if not weights and not exclusions:
        raise ValueError("The decomposition has no attribute with a probe and a positive weight; nothing to score.")
    idx, coefs, ones = _terms(columns, weights, exclusions)
    return _exact_scores(S, idx, coefs, ones)


def _terms(
    columns: Sequence[str], weights: Mapping[str, float], exclusions: Mapping[str, float]
) -> tuple[list[int], np.ndarray, list[bool]]:
    """The scoring terms in a fixed order (weights, then exclusions): column index, weight ``[m]`` float64, and
    whether the term reads ``1 - S`` (an exclusion)."""
    col = _column_index(tuple(columns))
    idx = [col[a] for a in weights] + [col[a] for a in exclusions]
    coefs = np.array([*weights.values(), *exclusions.values()], dtype=np.float64)
    return idx, coefs, [False] * len(weights) + [True] * len(exclusions)


def _exact_scores(S: np.ndarray, idx: Sequence[int], coefs: np.ndarray, ones: Sequence[bool]) -> np.ndarray:
    """The FRAME score ``[n]`` float64 of every row of ``S``: ``sum_j w_j * s_j`` (``w_j * (1 - s_j)`` for an
    exclusion) over the terms in order, divided by ``sum_j w_j``. Element by element in float64 (no BLAS), so a
    row's score does not depend on which other rows are scored with it (the blocked top-k rescoring relies on it)."""
    num = np.zeros(S.shape[0], dtype=np.float64)
    term = np.empty(S.shape[0], dtype=np.float64)
    for j, w, one in zip(idx, coefs, ones, strict=True):
        if one:
            np.subtract(1.0, S[:, j], out=term, dtype=np.float64)  # 1 - s, exact in float64 for a float32 s
            np.multiply(term, w, out=term)
        else:
            np.multiply(S[:, j], w, out=term, dtype=np.float64)  # s (float32 -> float64, exact) times w
        np.add(num, term, out=num)
    out: np.ndarray = num / float(coefs.sum())
    return out


#: From this many objects on, :func:`answer_from_scores` with ``top_k`` finds the answer in blocks (see
#: :func:`_blocked_top_k`): one pass over the query's columns instead of scoring every object in float64.
BLOCKED_TOP_K_FROM = 50_000
#: Rows per block of that pass (its float32 temporaries stay in the CPU cache; at 1M objects column-major, blocks of
#: 65,536 and 131,072 rows measured fastest, 16,384 and 262,144 slower).
TOP_K_BLOCK = 65_536
_U32 = 2.0**-24  # float32 unit roundoff


def _blocked_top_k(
    S: np.ndarray, idx: Sequence[int], coefs: np.ndarray, ones: Sequence[bool], k: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The rows of the ``k`` best scores and their exact scores (``[k]`` int64, ``[k]`` float64), the same as
    ``rank(_exact_scores(S, ...), k)``, ties included, or None when the shortcut does not apply (then score all).

    A float32 bound ``b_i = sum_j c_j s_ij`` (``c_j = -w_j`` for an exclusion; the constant ``sum`` of exclusion
    weights dropped) is computed block by block, in the cache. With scores in [0, 1] (probe outputs) its error is at
    most ``e = (m + 2) u sum_j w_j`` (``u = 2**-24``). With ``t`` the k-th best bound of a strided sample, every row
    whose bound is below ``t - 4e`` scores strictly below each of the >= k rows whose bound reaches ``t``; so only
    the rows at or above ``t - 4e`` (a few) are scored exactly, by the same element-wise float64 rule as every
    other answer, and ranked. None when fewer than k rows reach ``t``, or a sampled score is outside [0, 1].
    """
    n, m = S.shape[0], len(idx)
    signed = np.where(np.asarray(ones), -coefs, coefs)
    # the bound divided by the first weight (the same order), so the first column is added as it is
    if signed[0] <= 0:  # no weight, only exclusions: score them all
        return None
    c32 = (signed / float(signed[0])).astype(np.float32)  # c32[0] == 1
    step = max(1, n // RANK_SAMPLE_SIZE)
    sample = np.stack([S[::step, j] for j in idx], axis=1).astype(np.float32)
    if not (np.all(sample >= 0.0) and np.all(sample <= 1.0)):  # NaN fails both: not probe scores, score them all
        return None
    approx_sample = sample @ c32
    t = float(-np.partition(-approx_sample, k - 1)[k - 1])
    err = (m + 2) * _U32 * float(np.abs(c32).sum())
    low = np.float32(t - 4.0 * err)
    block = TOP_K_BLOCK
    acc = np.empty(min(n, block), dtype=np.float32)
    tmp = np.empty_like(acc)
    mask = np.empty(acc.shape[0], dtype=bool)
    rows: list[np.ndarray] = []
    bounds: list[np.ndarray] = []  # the bounds of those rows
    for start in range(0, n, block):
        stop = min(n, start + block)
        a, b, above = acc[: stop - start], tmp[: stop - start], mask[: stop - start]
        first = S[start:stop, idx[0]]
        if m == 1:
            a = first  # the bound is the column itself
        for i, (j, c) in enumerate(zip(idx[1:], c32[1:], strict=True)):
            prev = first if i == 0 else a
            if c == 1.0:  # the same float32 sums as a multiplication by +-1 first (exact), one pass fewer
                np.add(prev, S[start:stop, j], out=a)
            elif c == -1.0:
                np.subtract(prev, S[start:stop, j], out=a)
            else:
                np.multiply(S[start:stop, j], c, out=b)
                np.add(prev, b, out=a)
        np.greater_equal(a, low, out=above)
        hit = above.nonzero()[0]
        if hit.shape[0]:
            rows.append(hit + start)
            bounds.append(a[hit])
    if not rows or int(np.count_nonzero(np.concatenate(bounds) >= t)) < k:  # fewer than k rows reach t
        return None
    cand = np.concatenate(rows)
    exact = _exact_scores(S[np.ix_(cand, np.asarray(idx))], range(m), coefs, ones)  # only the query's columns gathered
    order = rank(exact, k)  # ``cand`` ascends, so ties by position are ties by row
    return cand[order], exact[order]


#: From this many scores on, a top-k first narrows the candidates with a threshold taken from a sample (:func:`rank`).
RANK_SAMPLE_FROM = 50_000
#: About how many scores that sample holds.
RANK_SAMPLE_SIZE = 4096


#: Below this many scores :func:`rank` with ``k`` sorts them all and keeps the first k (the same answer; for a
#: scene of a few hundred objects fewer numpy calls than partial selection).
RANK_FULL_SORT_BELOW = 1024


def rank(scores: np.ndarray, k: int | None = None) -> np.ndarray:
    """Row indices by score descending, ties by row index ascending (deterministic): all ``[n]`` of them, or with
    ``k`` the first ``min(k, n)`` of that same order.

    With ``k`` smaller than ``n`` the k best are found by partial selection (``argpartition``, linear time) and only
    those are sorted, instead of sorting every score: the answer is identical to ``rank(scores)[:k]``, ties at the
    cut included (the lowest rows among equal scores are kept). A NaN score ranks after every number, as in the full
    sort. From :data:`RANK_SAMPLE_FROM` scores on, the k-th best of a strided sample of about
    :data:`RANK_SAMPLE_SIZE` scores is a threshold; when at least k scores reach it (one comparison pass), the
    selection runs on those alone (else on all): the same answer, at about the cost of one pass.
    """
    scores = np.asarray(scores, dtype=np.float64)
    n = scores.shape[0]
    if k is None or k >= n:
        order: np.ndarray = np.lexsort((np.arange(n), -scores))
        return order
    if k < 1:
        raise ValueError(f"k must be a positive integer or None; got {k!r}.")
    if n < RANK_FULL_SORT_BELOW:  # a scene-sized vector: one sort costs less than the selection's extra passes
        return np.lexsort((np.arange(n), -scores))[:k]
    if n >= RANK_SAMPLE_FROM and k * 8 <= RANK_SAMPLE_SIZE:
        # The k-th best of a strided sample is a threshold t that at least k scores usually reach; when they do, the
        # top k (and every tie at the cut) lie among the scores reaching t, and one comparison pass finds them.
        sample = -scores[:: n // RANK_SAMPLE_SIZE]
        t = -np.partition(sample, k - 1)[k - 1]
        if not np.isnan(t):
            cand = np.flatnonzero(scores >= t)  # rows ascending, so ties in ``cand`` keep the row order
            if cand.shape[0] >= k:
                picked: np.ndarray = cand[_top_k(-scores[cand], k)]
                return picked
    return _top_k(-scores, k)


def _top_k(keys: np.ndarray, k: int) -> np.ndarray:
    """Positions of the ``k`` smallest ``keys`` (``k < len(keys)``), ordered by key then position; NaN last."""
    n = keys.shape[0]
    if k >= n:
        order: np.ndarray = np.lexsort((np.arange(n), keys))
        return order
    part = np.argpartition(keys, k - 1)[:k]  # the k smallest keys; which of several equal ones at the cut is open
    cut = keys[part].max()
    if np.isnan(cut):  # fewer than k numbers: NaNs reach the top k, rare enough for the full sort
        order = np.lexsort((np.arange(n), keys))[:k]
        return order
    sure = part[keys[part] < cut]  # every key below the cut is among the k smallest
    at_cut = np.flatnonzero(keys == cut)[: k - sure.shape[0]]  # ties at the cut: the lowest rows, as the full sort
    sel = np.concatenate([sure, at_cut])
    order = sel[np.lexsort((sel, keys[sel]))]
    return order


def nothing_to_rank_note(decomposition: DecompositionLike) -> str:
    """Why an answer ranks nothing: the query asked for attributes, but none has a probe (:data:`NOTE_NO_PROBE`), or
    nothing in it was recognised (:data:`NOTE_NOTHING_RECOGNISED`)."""
    asked = any(float(w) > 0 for w in decomposition.weights.values()) or any(
        float(w) > 0 for w in decomposition.exclusions.values()
    )
    return NOTE_NO_PROBE if asked else NOTE_NOTHING_RECOGNISED


def answer_from_scores(
    S: np.ndarray,
    columns: Sequence[str],
    object_ids: Sequence[str],
    decomposition: DecompositionLike,
    top_k: int | None = None,
    scene_id: str | None = None,
    scores: np.ndarray | None = None,
    terms: tuple[dict[str, float], dict[str, float], list[str]] | None = None,
) -> Answer:
    """Rank objects from a score matrix ``S`` ``[n_objects, len(columns)]`` and build an :class:`Answer` with evidence.

    ``scores``: the ``[n_objects]`` scores when already computed (default :func:`score_objects` of ``S``);
    ``terms``: :func:`usable_terms` of ``columns`` and ``decomposition`` when already computed."""
    if top_k is not None and top_k < 1:
        raise ValueError(f"top_k must be a positive integer or None; got {top_k!r}.")
    weights, exclusions, dropped = terms if terms is not None else usable_terms(columns, decomposition)
    notes = []
    if dropped:
        notes.append(f"no probe for {', '.join(dropped)} (dropped)")
    if not weights and not exclusions:
        notes.append(nothing_to_rank_note(decomposition))
        return Answer(ranked=[], dropped=dropped, note="; ".join(notes), scene_id=scene_id)
    S = np.asarray(S)
    if S.ndim != 2 or S.shape[1] != len(columns):
        raise ValueError(f"S must be [n_objects, {len(columns)}] (one column per attribute); got shape {S.shape}.")
    idx, coefs, ones = _terms(columns, weights, exclusions)
    fast = None
    if scores is None and top_k is not None and top_k * 8 <= RANK_SAMPLE_SIZE and S.shape[0] >= BLOCKED_TOP_K_FROM:
        fast = _blocked_top_k(S, idx, coefs, ones, top_k)
    if fast is not None:
        order, top_scores = fast
    else:
        if scores is None:
            scores = _exact_scores(S, idx, coefs, ones)
        order = rank(scores, top_k)
        top_scores = np.asarray(scores)[order]
    col = _column_index(tuple(columns))
    used = list(weights) + [a for a in exclusions if a not in weights]
    used_idx = [col[a] for a in used]
    rows = order.tolist()
    # one fancy index and one tolist() instead of a numpy scalar per value (the same Python floats)
    values = np.asarray(S)[order][:, used_idx].tolist() if rows else []
    ranked = [
        RankedObject(object_id=object_ids[i], row=i, score=sc, evidence=dict(zip(used, ev, strict=True)))
        for i, sc, ev in zip(rows, top_scores.tolist(), values, strict=True)
    ]
    return Answer(
        ranked=ranked, weights=weights, exclusions=exclusions, dropped=dropped, note="; ".join(notes), scene_id=scene_id
    )


def retrieve(
    scene: Scene,
    probes: ProbeSet,
    decomposition: DecompositionLike,
    top_k: int | None = None,
    lazy: bool = False,
) -> Answer:
    """Answer a decomposed query on a scene.

    Eager (default): uses the scene's score cache for ``probes`` (computed and stored in the scene when missing or
    outdated, see :func:`frame_retrieval.probes.cache.ensure_cache`). Lazy: evaluates only the probes with w > 0.
    """
    from frame_retrieval.probes.cache import ensure_cache, lazy_scores

    weights, exclusions, _ = usable_terms(probes.attributes, decomposition)
    if lazy:
        cols = list(weights) + [a for a in exclusions if a not in weights]
        S = lazy_scores(scene, probes, cols)
    else:
        cols = list(probes.attributes)
        S = ensure_cache(scene, probes)
    return answer_from_scores(S, cols, scene.object_ids, decomposition, top_k=top_k, scene_id=scene.scene_id)


#: Longest caption :func:`format_answer` prints (longer ones are cut with "…").
CAPTION_WIDTH = 40
#: Most evidence terms :func:`format_answer` prints per object (the query's heaviest attributes first).
EVIDENCE_TERMS = 3


def _cut(text: str, width: int) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= width else text[: width - 1].rstrip() + "…"


def describe_object(scene: Scene, row: int) -> dict[str, Any]:
    """What a person needs to find object ``row`` of ``scene``: ``{"category", "caption", "room", "room_type"}``.

    ``caption`` is the short caption (the caption's ``Type:`` field) when there is one, else the full caption;
    ``room_type`` is the type of the object's room (``"bedroom"``), or None when the room is unknown.
    """
    o = scene.objects[row]
    room_type = None
    for r in scene.rooms:
        if r.room_id == o.room:
            room_type = r.room_type
            break
    return {"category": o.category, "caption": (o.short_caption or o.caption).strip(), "room": o.room,
            "room_type": room_type}


def format_answer(answer: Answer, scene: Scene | None = None, caption_width: int = CAPTION_WIDTH) -> str:
    """Human-readable ranking: a header with the weights, then one row per object.

    Without ``scene``: rank, object id, score and evidence. With the ``scene`` the answer was computed on: rank,
    object id, category, short caption (cut to ``caption_width`` characters), room, score and the evidence of the
    query's :data:`EVIDENCE_TERMS` heaviest attributes (``not a=...`` for an exclusion: the probe's score, low is good).
    """
    lines = []
    terms = [f"{a}={w:g}" for a, w in answer.weights.items()] + [f"not {a}={w:g}" for a, w in answer.exclusions.items()]
    if terms:
        lines.append("weights: " + ", ".join(terms))
    if answer.note:
        lines.append(f"note: {answer.note}")
    if scene is None:
        for k, r in enumerate(answer.ranked, 1):
            ev = "  ".join(f"{a}={s:.3f}" for a, s in r.evidence.items())
            lines.append(f"{k:>3}. {r.object_id:<24} {r.score:.4f}   {ev}")
        return "\n".join(lines)
    heavy = sorted(
        [(w, a, False) for a, w in answer.weights.items()] + [(w, a, True) for a, w in answer.exclusions.items()],
        key=lambda t: -t[0],
    )
    rows = [("#", "object", "category", "caption", "room", "score", "evidence")]
    for k, r in enumerate(answer.ranked, 1):
        d = describe_object(scene, r.row)
        room = "-" if d["room"] is None else (f"{d['room']} ({d['room_type']})" if d["room_type"] else str(d["room"]))
        shown = [f"{'not ' if neg else ''}{a}={r.evidence[a]:.2f}" for _, a, neg in heavy if a in r.evidence]
        more = len(shown) - EVIDENCE_TERMS
        evidence = " ".join(shown[:EVIDENCE_TERMS]) + (f" (+{more} more)" if more > 0 else "")
        rows.append((f"{k}.", r.object_id, d["category"], _cut(d["caption"], caption_width) or "-", room,
                     f"{r.score:.3f}", evidence))
    if len(rows) > 1:
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
        for row in rows:
            cells = [c.rjust(widths[0]) if i == 0 else c.ljust(widths[i]) for i, c in enumerate(row[:-1])]
            lines.append("  ".join([*cells, row[-1]]).rstrip())
    return "\n".join(lines)


def carry_note(answer: Answer, decomposition: DecompositionLike) -> Answer:
    """Carry the decomposition's note into ``answer`` where the user must see it.

    Into an empty answer (why nothing ranks), and into any answer when the decomposer says the object asked for is
    not in the vocabulary (the ranking then reads only the query's other attributes, e.g. "a ceramic vase").
    """
    from dataclasses import replace

    note = carried_note(answer.note, bool(answer.ranked), decomposition)
    return answer if note == answer.note else replace(answer, note=note)


def carried_note(note: str, ranked: bool, decomposition: DecompositionLike) -> str:
    """The note of an answer (``ranked``: whether it ranks anything) with the decomposition's note carried in, as
    :func:`carry_note` does (also for a cross-scene search answer)."""
    from frame_retrieval.queries.lexicon import NOTE_TARGET_UNKNOWN

    dnote = str(getattr(decomposition, "note", "") or "")
    if not dnote or dnote in note:
        return note
    if not ranked:
        return f"{note} ({dnote})" if note else dnote
    if dnote.startswith(NOTE_TARGET_UNKNOWN):
        return f"{dnote}; {note}" if note else dnote
    return note


@dataclass(frozen=True)
class QueryRun:
    """One query answered on one scene by :func:`run_query`.

    Attributes:
        answer: the ranked answer (the decomposition's note carried in, :func:`carry_note`); None with
            ``build_answer=False``.
        decomposition: what the decomposer made of the text (``queries.Decomposition``).
        scores: ``[n_objects]`` float64 score of every object in scene order (zeros when nothing could be ranked).
        decompose_ms, rank_ms: wall-clock of the decomposition and of scoring + ranking, in ms.
    """

    answer: Answer | None
    decomposition: Any
    scores: np.ndarray
    decompose_ms: float
    rank_ms: float

    def decomposition_json(self) -> dict[str, Any]:
        """The decomposition as JSON (``weights``, ``exclusions``, and ``unknown``, ``note``, ``backend`` when known)."""
        return decomposition_json(self.decomposition)


def decomposition_json(decomposition: DecompositionLike) -> dict[str, Any]:
    """``decomposition.to_json()`` when it has one, else ``{"weights", "exclusions"}``."""
    to_json = getattr(decomposition, "to_json", None)
    if callable(to_json):
        out: dict[str, Any] = to_json()
        return out
    return {"weights": dict(decomposition.weights), "exclusions": dict(decomposition.exclusions)}


def run_query(
    scene: Scene,
    probes: ProbeSet,
    text: str,
    decomposer: Any,
    *,
    top_k: int | None = 5,
    lazy: bool = False,
    scores: np.ndarray | None = None,
    score_fn: Callable[[np.ndarray, Any], np.ndarray] | None = None,
    build_answer: bool = True,
    decomposition: Any = None,
    object_ids: Sequence[str] | None = None,
) -> QueryRun:
    """THE query path of FRAME: decompose ``text``, read the scene's evidence, score and rank its objects.

    ``frame query`` (through :func:`query_memory`), the HTTP service and the FRAME methods
    (:class:`frame_retrieval.methods.frame.FrameRetriever`) all answer through this function.

    Args:
        scene: the scene (its eager score cache is used, or computed in RAM when missing, see
            :func:`frame_retrieval.probes.cache.ensure_cache`).
        probes: the probe set; its attributes are the columns of the score matrix.
        text: the query (a composition name for the oracle decomposer).
        decomposer: anything with ``decompose(text)`` (``queries.get_decomposer(...)``).
        top_k: how many objects the answer lists (None: all).
        lazy: evaluate only the probes the query needs instead of the cache (``frame query --lazy``).
        scores: the scene's score matrix ``S_s`` ``[n_objects, probes.n_attributes]`` when the caller holds it
            already (the service keeps it in RAM); skips the cache lookup.
        score_fn: ``(S [n_objects, n_attributes], decomposition) -> [n_objects]`` scores; default the paper's rule
            :func:`score_objects` (the rule variants of :mod:`frame_retrieval.methods.frame_rules` pass their own).
        build_answer: False skips building the :class:`Answer` (the benchmark needs only ``scores``).
        decomposition: an already decomposed query (then ``text`` is only carried; ``decompose_ms`` is 0).
        object_ids: ``scene.object_ids`` when the caller holds them (the service does).

    Returns:
        a :class:`QueryRun`.
    """
    import time

    from frame_retrieval.probes.cache import ensure_cache, lazy_scores

    t0 = time.perf_counter()
    dec = decomposition if decomposition is not None else decomposer.decompose(text)
    t1 = time.perf_counter()
    terms = usable_terms(probes.attributes, dec)
    weights, exclusions, _ = terms
    if lazy:
        cols = list(weights) + [a for a in exclusions if a not in weights]
        S = lazy_scores(scene, probes, cols)
        terms = usable_terms(cols, dec)
    else:
        cols = probes.attributes
        S = scores if scores is not None else ensure_cache(scene, probes)
    if weights or exclusions:
        per_object = score_fn(S, dec) if score_fn is not None else score_objects(S, cols, dec, terms=terms)
    else:
        per_object = np.zeros(scene.n_objects)
    answer = None
    if build_answer:
        answer = carry_note(
            answer_from_scores(S, cols, object_ids if object_ids is not None else scene.object_ids, dec,
                               top_k=top_k, scene_id=scene.scene_id,
                               scores=per_object if weights or exclusions else None, terms=terms),
            dec,
        )
    t2 = time.perf_counter()
    return QueryRun(answer=answer, decomposition=dec, scores=per_object, decompose_ms=(t1 - t0) * 1e3,
                    rank_ms=(t2 - t1) * 1e3)


def query_memory(
    memory: str | Any,
    probes_dir: str | Any | None,
    scene_id: str,
    text: str,
    top_k: int | None = 5,
    backend: str = "lexicon",
    lazy: bool = False,
    decomposer_config: Mapping[str, Any] | None = None,
) -> tuple[Answer, dict[str, Any], Scene]:
    """Load a stored scene and answer ``text`` on it with :func:`run_query` (the `frame query` command).

    ``memory``: a memory folder, an SQLite file or a ``postgresql://`` URL (:func:`frame_retrieval.memory.db.open_store`).

    Uses the scene's stored score cache when it is valid for the probes; otherwise scores in memory (eager: all
    probes, the cache is not written back; use `frame probes cache` to ingest). ``probes_dir=None`` answers with
    the measured default of :mod:`frame_retrieval.probes.shipped` (``DEFAULT_WITHOUT_PROBES``): the shipped caption
    probes, or zero-shot caption similarity (then the decomposition JSON is ``{"method": "zs-caption", ...}``);
    a ValueError names the problem when the scene's captions do not fit it. ``decomposer_config`` goes to the
    backend (for ``"llm"``: ``base_url``, ``model``, ``timeout_s``, ``cache_dir``). Returns (answer, decomposition
    JSON, the scene), the scene for :func:`describe_object` / ``format_answer(answer, scene)``.
    """
    from frame_retrieval.memory.db import open_reader
    from frame_retrieval.probes.model import ProbeSet
    from frame_retrieval.queries.factory import get_decomposer

    decomposer = get_decomposer(backend, **dict(decomposer_config or {}))  # a bad backend/endpoint fails first
    if probes_dir is None:
        from frame_retrieval.probes import shipped

        if shipped.DEFAULT_WITHOUT_PROBES == "zero-shot":
            with open_reader(memory) as store:
                scene = store.load(scene_id)
            zs = shipped.caption_similarity_answer(scene, text, top_k=top_k)
            return zs, {"method": "zs-caption", "weights": {}, "exclusions": {}}, scene
        probes = shipped.shipped_probes()
    else:
        probes = ProbeSet.load(probes_dir)
    with open_reader(memory) as store:
        scene = store.load(scene_id)
    if probes_dir is None:
        shipped.check_fits(scene, probes)
    run = run_query(scene, probes, text, decomposer, top_k=top_k, lazy=lazy)
    assert run.answer is not None
    return run.answer, run.decomposition_json(), scene

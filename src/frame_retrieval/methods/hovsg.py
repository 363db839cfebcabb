"""HOV-SG: hierarchical decomposition, room + category filter, LLM rerank (paper section 5.1, appendix B "HOV-SG").

Two LLM calls per query and scene (temperature 0):

1. decomposition into JSON ``{"room", "category", "attributes"}`` (max 100 tokens). It does not depend on the
   scene; it is asked once per (query, scene) as in the paper's per-pair loop (a caching client answers repeats);
2. reranking of the filtered candidates, shown with their full captions (max 250 tokens).

Filter (HSSD scenes are single-floor, so the paper reduces floor -> region -> object to room -> object):

* room: when the room is not ``"any"`` and the scene has rooms, keep the objects whose room type matches (compared
  without case, spaces, ``_`` or ``-``); when no object matches, the room filter is dropped;
* category: the objects whose raw category or short caption contains the category word (whole words, a trailing
  plural ``s`` tolerated); when none does, every object passes. The kept objects are ordered by the cosine between
  the category and their short caption (``text_encoder``; ties in scene order) and the top 30 are the candidates.

Full ranking: the LLM's order, then the other candidates in filter order, then every other object by query-caption
cosine (``text_encoder`` vs the scene's ``"text"`` array; ties in scene order). An unusable decomposition becomes
``room="any"``, ``category=<the query>``, no attributes; an unusable rerank answer keeps the filter order.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from frame_retrieval.llm.client import parse_json_object
from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._baselines import l2_rows
from frame_retrieval.methods._llm_common import LLMMethod, full_ranking, full_text, order_by, rank_result, short_text
from frame_retrieval.methods.base import RankResult
from frame_retrieval.methods.registry import LLM_RERANKING, register

logger = logging.getLogger(__name__)

TOPK_CAT = 30
DECOMPOSE_MAX_TOKENS = 100
RERANK_MAX_TOKENS = 250
#: the rooms the decomposition prompt offers (paper appendix "HOV-SG").
ROOMS = ("bedroom", "bathroom", "kitchen", "living_room", "dining_room", "office", "kids_room")


@dataclass(frozen=True)
class HovsgQuery:
    """A parsed step-1 decomposition: room (``"any"`` when unspecified), category, attribute words."""

    room: str
    category: str
    attributes: tuple[str, ...]


def _norm_room(text: str) -> str:
    return re.sub(r"[\s_\-]+", "", text.strip().lower())


def parse_decomposition(text: str | None, query: str) -> HovsgQuery | None:
    """The decomposition in an answer, or None when it holds no JSON object with a usable ``category``.

    A missing or non-string room is ``"any"``; ``attributes`` may be a list or a comma-separated string.
    """
    obj = parse_json_object(text) if text else None
    if obj is None:
        return None
    cat = obj.get("category")
    if not isinstance(cat, str) or not cat.strip():
        return None
    room = obj.get("room")
    room_s = room.strip().lower() if isinstance(room, str) and room.strip() else "any"
    attrs = obj.get("attributes", [])
    if isinstance(attrs, str):
        attrs = attrs.split(",")
    words: tuple[str, ...] = ()
    if isinstance(attrs, list):
        words = tuple(str(a).strip() for a in attrs if isinstance(a, str | int | float) and str(a).strip())
    return HovsgQuery(room=room_s, category=cat.strip().lower(), attributes=words)


def hovsg_decompose_prompt(query: str) -> str:
    """Step-1 prompt. Follows paper appendix "HOV-SG" (app:prompt-hovsg), step 1: same fields and rules, own wording."""
    rooms = ", ".join(ROOMS)
    return (
        "Break this object request down into structured fields.\n"
        f'Request: "{query}"\n\n'
        "Return JSON with three fields:\n"
        f'- room: the room the object is most likely in ({rooms}), or "any" when the request does not say\n'
        "- category: the main object class (chair, lamp, table, ...)\n"
        '- attributes: a list of the descriptive words (e.g. ["wooden", "small"])\n\n'
        "Reply with valid JSON only, for example:\n"
        '{"room": "bedroom", "category": "bed", "attributes": ["large"]}'
    )


def hovsg_rerank_prompt(scene: Scene, query: str, dec: HovsgQuery, candidates: Sequence[int]) -> str:
    """Step-2 prompt over ``candidates`` (scene rows, shown as 1..K in filter order).

    Follows paper appendix "HOV-SG" (app:prompt-hovsg), step 2: the decomposition and full captions.
    """
    lines = [f"{k + 1}. {full_text(scene.objects[i])}" for k, i in enumerate(candidates)]
    n = len(candidates)
    return (
        f'Original request: "{query}"\n'
        f"Hierarchical decomposition: room={dec.room}, category={dec.category}, "
        f"attributes={', '.join(dec.attributes) or 'none'}\n\n"
        "Candidates (already filtered by room and category):\n"
        + "\n".join(lines)
        + f"\n\nRank all {n} candidates by relevance to the original request, best first.\n"
        "Reply with comma-separated 1-based indices and nothing else."
    )


def _category_match(scene: Scene, category: str) -> np.ndarray:
    """``[n_objects]`` bool: the object's raw category or short caption contains ``category`` as whole words."""
    base = re.sub(r"[\s_\-]+", " ", category.strip().lower())
    variants = {base, base + "s"}
    if len(base) > 3 and base.endswith("s"):
        variants.add(base[:-1])
    pats = [re.compile(r"\b" + re.escape(v) + r"\b") for v in variants if v]
    out = np.zeros(scene.n_objects, dtype=bool)
    for i, o in enumerate(scene.objects):
        text = (o.category.replace("_", " ") + " " + short_text(o)).lower()
        out[i] = any(p.search(text) for p in pats)
    return out


class HOVSG(LLMMethod):
    """LLM decomposition into room / category / attributes, room + category filter (top 30), LLM rerank.

    Args:
        topk_cat: candidates kept by the category filter (paper: 30).
        decompose_max_tokens / rerank_max_tokens: answer budgets (paper: 100 / 250).
    """

    name = "hovsg"
    needs = frozenset({"llm", "text", "text_encoder"})

    def __init__(
        self,
        topk_cat: int = TOPK_CAT,
        decompose_max_tokens: int = DECOMPOSE_MAX_TOKENS,
        rerank_max_tokens: int = RERANK_MAX_TOKENS,
    ) -> None:
        self.topk_cat = topk_cat
        self.decompose_max_tokens = decompose_max_tokens
        self.rerank_max_tokens = rerank_max_tokens

    def decompose(self, query: str) -> tuple[HovsgQuery, float]:
        """Step 1: (decomposition, LLM ms); an unusable answer gives ``room="any", category=query`` (logged)."""
        text, ms = self.call(hovsg_decompose_prompt(query), self.decompose_max_tokens)
        dec = parse_decomposition(text, query)
        if dec is None:
            self.n_fallbacks_ += 1
            if text is not None:
                logger.warning("%s: unusable decomposition %r; using room=any, category=<query>", self.name, text[:200])
            dec = HovsgQuery(room="any", category=query.strip().lower(), attributes=())
        return dec, ms

    def candidates(self, scene: Scene, dec: HovsgQuery) -> list[int]:
        """The filtered candidates (rows), best first: room filter, category filter, top ``topk_cat`` by cosine."""
        n = scene.n_objects
        keep = np.ones(n, dtype=bool)
        if dec.room != "any" and scene.rooms:
            want = _norm_room(dec.room)
            types = {r.room_id: _norm_room(r.room_type) for r in scene.rooms}
            in_room = np.array([o.room is not None and types.get(o.room) == want for o in scene.objects], dtype=bool)
            if in_room.any():
                keep = in_room
            else:
                logger.debug(
                    "%s: no object of scene %s in room %r; room filter dropped", self.name, scene.scene_id, dec.room
                )
        match = _category_match(scene, dec.category) & keep
        if match.any():
            keep = match
        caps = self.queries_.matrix([short_text(o) for o in scene.objects])  # [n, d], memoised by text
        q, _ = self.queries_.get(dec.category)
        sim = l2_rows(caps) @ (q / max(float(np.linalg.norm(q)), 1e-12))
        order = [i for i in order_by(sim) if keep[i]]
        return order[: self.topk_cat]

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        t0, fallback = self.begin(scene, query)
        n = scene.n_objects
        if n == 0:
            return rank_result(scene, [], 0.0, t0)
        dec, ms1 = self.decompose(query)
        cands = self.candidates(scene, dec)
        local, ms2 = self.call_indices(
            hovsg_rerank_prompt(scene, query, dec, cands), self.rerank_max_tokens, len(cands)
        )
        reranked = [cands[k] for k in local] if local is not None else []
        return rank_result(scene, full_ranking(n, reranked, cands, fallback), ms1 + ms2, t0)


register("hovsg", HOVSG, LLM_RERANKING, "HOV-SG",
         "LLM decomposes into room/category/attributes, room + category filter (top 30), LLM rerank "
         "with full captions",
         needs=HOVSG.needs, input_kind="caption")

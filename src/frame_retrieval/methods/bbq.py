"""BBQ (Beyond Bare Queries): two-stage LLM filter and rerank (paper section 5.1, appendix B "BBQ").

Two LLM calls per query and scene (temperature 0):

1. stage 1 lists every object by its short caption and keeps up to 15 candidate indices (max 150 tokens);
2. stage 2 shows the candidates with full captions, 3D position (bbox centre) and extent (bbox size) and up to 3
   scene-graph edges each, and asks to rank all of them (max 300 tokens).

The paper's stage-2 edges also carry a relation "reasoning" text; our scene graphs store none, so edges are shown
as ``relation a neighbour`` only. BBQ's anchor-resolution module is not used (the paper does not exercise it).

Full ranking: stage-2 order, then the other stage-1 candidates in stage-1 order, then every other object by
query-caption cosine (``text_encoder`` vs the scene's ``"text"`` array; ties in scene order). An unusable stage-1
answer takes the 15 best objects by that cosine as candidates (stage 2 still runs, so every query makes two calls);
an unusable stage-2 answer keeps the stage-1 order.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods import cg_llm as _cg_llm  # noqa: F401  (registers CG-LLM first: the paper's table order)
from frame_retrieval.methods._llm_common import (
    Adjacency,
    LLMMethod,
    format_xyz,
    full_ranking,
    full_text,
    rank_result,
    short_text,
)
from frame_retrieval.methods.base import RankResult
from frame_retrieval.methods.registry import LLM_RANKING, register

logger = logging.getLogger(__name__)

STAGE1_MAX_KEEP = 15
STAGE1_MAX_TOKENS = 150
STAGE2_MAX_TOKENS = 300
EDGES = 3


def bbq_stage1_prompt(scene: Scene, query: str, keep: int = STAGE1_MAX_KEEP) -> str:
    """Stage-1 filter prompt. Follows paper appendix "BBQ" (app:prompt-bbq), stage 1: same fields, own wording."""
    lines = [f"{i + 1}. {short_text(o)}" for i, o in enumerate(scene.objects)]
    return (
        f"A scene contains {scene.n_objects} objects, listed by short type:\n\n"
        + "\n".join(lines)
        + f'\n\nThe user is looking for: "{query}"\n\n'
        f"Pick up to {keep} candidate indices of objects that could match.\n"
        "Reply with comma-separated 1-based indices and nothing else."
    )


def bbq_stage2_prompt(scene: Scene, query: str, candidates: Sequence[int], edges: int = EDGES) -> str:
    """Stage-2 rerank prompt over ``candidates`` (scene rows, shown as 1..K in that order).

    Follows paper appendix "BBQ" (app:prompt-bbq), stage 2: full caption, position/extent and edges per candidate.
    """
    adj = Adjacency(scene)
    blocks = []
    for k, i in enumerate(candidates):
        o = scene.objects[i]
        rel = adj.phrases(i, edges, article=True)
        blocks.append(
            f"{k + 1}. {full_text(o)}\n"
            f"   Position: {format_xyz(o.center)} / extent {format_xyz(o.size)}\n"
            f"   Edges: {'; '.join(rel) if rel else 'none'}"
        )
    n = len(candidates)
    return (
        f'The user is looking for: "{query}"\n\n'
        "Candidates, each with its full caption, 3D position (box centre, metres) / extent (box size, metres) and "
        "scene-graph edges:\n\n" + "\n".join(blocks) + f"\n\nRank all {n} candidates from most to least relevant.\n"
        "Reply with comma-separated 1-based indices and nothing else, listing every candidate."
    )


class BBQ(LLMMethod):
    """Stage 1 keeps up to 15 candidates from short captions; stage 2 reranks them with full captions, position
    and extent, and edges.

    Args:
        keep: stage-1 candidates (paper: 15).
        edges: edges shown per stage-2 candidate (not given by the paper; 3 as in the other LLM baselines).
        stage1_max_tokens / stage2_max_tokens: answer budgets (paper: 150 / 300).
    """

    name = "bbq"
    needs = frozenset({"llm", "text", "text_encoder"})

    def __init__(
        self,
        keep: int = STAGE1_MAX_KEEP,
        edges: int = EDGES,
        stage1_max_tokens: int = STAGE1_MAX_TOKENS,
        stage2_max_tokens: int = STAGE2_MAX_TOKENS,
    ) -> None:
        self.keep = keep
        self.edges = edges
        self.stage1_max_tokens = stage1_max_tokens
        self.stage2_max_tokens = stage2_max_tokens

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        t0, fallback = self.begin(scene, query)
        n = scene.n_objects
        if n == 0:
            return rank_result(scene, [], 0.0, t0)
        keep = min(self.keep, n)
        stage1, ms1 = self.call_indices(bbq_stage1_prompt(scene, query, keep), self.stage1_max_tokens, n, limit=keep)
        candidates = stage1 if stage1 is not None else fallback[:keep]
        local, ms2 = self.call_indices(
            bbq_stage2_prompt(scene, query, candidates, self.edges), self.stage2_max_tokens, len(candidates)
        )
        stage2 = [candidates[k] for k in local] if local is not None else []
        return rank_result(scene, full_ranking(n, stage2, candidates, fallback), ms1 + ms2, t0)


register("bbq", BBQ, LLM_RANKING, "BBQ",
         "LLM keeps up to 15 candidates from short captions, then reranks them with full captions, "
         "3D position/extent and edges",
         needs=BBQ.needs, input_kind="caption")

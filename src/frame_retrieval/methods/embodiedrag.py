"""EmbodiedRAG: visual retrieval, then LLM reranking over 1-hop subgraphs (paper section 5.1, appendix B
"EmbodiedRAG").

Retrieval: the top 20 objects by visual-text cosine (``visual_text_encoder`` on the query, SigLIP's text tower in
the paper, vs ``l2norm`` of the scene's ``"visual"`` array). Rerank: one LLM call (max 200 tokens, temperature 0)
shows each candidate's full caption and its local subgraph (up to 3 scene-graph neighbours, named by their short
captions) and asks to rank all candidates.

Full ranking: the LLM's order, then the other retrieved candidates in cosine order, then every other object in
cosine order (ties in scene order); an unusable answer leaves the cosine order.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._llm_common import Adjacency, LLMMethod, full_ranking, full_text, rank_result
from frame_retrieval.methods.base import RankResult
from frame_retrieval.methods.registry import LLM_RERANKING, register

logger = logging.getLogger(__name__)

TOPK = 20
NEIGHBOURS = 3
MAX_TOKENS = 200


def embodiedrag_prompt(scene: Scene, query: str, candidates: Sequence[int], neighbours: int = NEIGHBOURS) -> str:
    """The rerank prompt over ``candidates`` (scene rows, shown as 1..K in retrieval order).

    Follows paper appendix "EmbodiedRAG" (app:prompt-erag): full caption and local subgraph per candidate.
    """
    adj = Adjacency(scene)
    blocks = []
    for k, i in enumerate(candidates):
        sub = adj.phrases(i, neighbours, article=False)
        blocks.append(f"{k + 1}. {full_text(scene.objects[i])}\n   Local subgraph: {'; '.join(sub) if sub else 'none'}")
    n = len(candidates)
    return (
        f'The user is looking for: "{query}"\n\n'
        f"The top {n} retrieved candidates, each with its local subgraph (scene-graph neighbors):\n\n"
        + "\n".join(blocks)
        + f"\n\nRank all {n} candidates from most to least relevant.\n"
        "Reply with comma-separated 1-based indices and nothing else."
    )


class EmbodiedRAG(LLMMethod):
    """Visual-text cosine top 20, reranked by one LLM call over full captions and 1-hop subgraphs.

    Args:
        top_k: retrieved candidates (paper: 20).
        neighbours: neighbours per candidate (paper: 3).
        max_tokens: answer budget (paper: 200).
    """

    name = "embodiedrag"
    needs = frozenset({"llm", "visual", "visual_text_encoder"})
    fallback_encoder = "visual_text_encoder"
    fallback_array = "visual"

    def __init__(self, top_k: int = TOPK, neighbours: int = NEIGHBOURS, max_tokens: int = MAX_TOKENS) -> None:
        self.top_k = top_k
        self.neighbours = neighbours
        self.max_tokens = max_tokens

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        t0, retrieval = self.begin(scene, query)
        n = scene.n_objects
        if n == 0:
            return rank_result(scene, [], 0.0, t0)
        candidates = retrieval[: min(self.top_k, n)]
        local, ms = self.call_indices(
            embodiedrag_prompt(scene, query, candidates, self.neighbours), self.max_tokens, len(candidates)
        )
        reranked = [candidates[k] for k in local] if local is not None else []
        return rank_result(scene, full_ranking(n, reranked, retrieval), ms, t0)


register("embodiedrag", EmbodiedRAG, LLM_RERANKING, "EmbodiedRAG",
         "visual-text cosine top 20, LLM rerank with full captions and 1-hop subgraphs (3 neighbours)",
         needs=EmbodiedRAG.needs, input_kind="visual")

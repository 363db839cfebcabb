"""CG-LLM: ConceptGraphs' LLM grounding step as a ranker (paper section 5.1, appendix B "CG-LLM").

One LLM call per query and scene: the prompt lists every object by its short caption (the caption's ``Type:``
field) with up to 3 scene-graph neighbours (``[neighbors: on a table; next to a chair]``) and asks for the top 20
indices, best first, as comma-separated 1-based indices (max 200 output tokens, temperature 0).

Full ranking: the LLM's indices in its order, then every other object by query-caption cosine (``text_encoder`` on
the query vs the scene's ``"text"`` array; ties in scene order). An unusable answer leaves the cosine order.
"""

from __future__ import annotations

import logging

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._llm_common import Adjacency, LLMMethod, full_ranking, rank_result, short_text
from frame_retrieval.methods.base import RankResult
from frame_retrieval.methods.registry import LLM_RANKING, register

logger = logging.getLogger(__name__)

TOP_K = 20
NEIGHBOURS = 3
MAX_TOKENS = 200


def cg_llm_prompt(scene: Scene, query: str, top_k: int = TOP_K, neighbours: int = NEIGHBOURS) -> str:
    """The ranking prompt. Follows paper appendix "CG-LLM" (app:prompt-cgllm): same fields and rules, own wording.

    Args:
        top_k: how many indices to ask for (capped at the number of objects).
        neighbours: scene-graph neighbours shown per object.
    """
    adj = Adjacency(scene)
    lines = []
    for i, obj in enumerate(scene.objects):
        nbrs = adj.phrases(i, neighbours, article=True)
        tail = f"  [neighbors: {'; '.join(nbrs)}]" if nbrs else ""
        lines.append(f"{i + 1}. {short_text(obj)}{tail}")
    k = min(top_k, scene.n_objects)
    return (
        "You are an object retrieval assistant for a 3D scene graph.\n"
        f"The scene holds {scene.n_objects} objects. Each is given by its short type, followed by its "
        "scene-graph neighbors:\n\n" + "\n".join(lines) + f'\n\nThe user is looking for: "{query}"\n\n'
        f"Give the {k} object indices most likely to match, from best to worst.\n"
        "Reply with comma-separated 1-based indices and nothing else."
    )


class CGLLM(LLMMethod):
    """One LLM call ranks a scene's objects from short captions and up to 3 neighbours; top 20.

    Args:
        top_k: indices asked for (paper: 20).
        neighbours: neighbours shown per object (paper: up to 3).
        max_tokens: answer budget (paper: 200).
    """

    name = "cg-llm"
    needs = frozenset({"llm", "text", "text_encoder"})

    def __init__(self, top_k: int = TOP_K, neighbours: int = NEIGHBOURS, max_tokens: int = MAX_TOKENS) -> None:
        self.top_k = top_k
        self.neighbours = neighbours
        self.max_tokens = max_tokens

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        t0, fallback = self.begin(scene, query)
        n = scene.n_objects
        if n == 0:
            return rank_result(scene, [], 0.0, t0)
        prompt = cg_llm_prompt(scene, query, self.top_k, self.neighbours)
        rows, llm_ms = self.call_indices(prompt, self.max_tokens, n, limit=min(self.top_k, n))
        return rank_result(scene, full_ranking(n, rows or [], fallback), llm_ms, t0)


register("cg-llm", CGLLM, LLM_RANKING, "CG-LLM",
         "one LLM call ranks objects from short captions and up to 3 scene-graph neighbours (top 20)",
         needs=CGLLM.needs, input_kind="caption")

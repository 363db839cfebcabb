"""ZS-V+C: reciprocal rank fusion of ZS-Visual and ZS-Caption (paper section 5.1).

score(o, q) = 1 / (k + rank_vis(o)) + 1 / (k + rank_cap(o)), ranks 1-based, each ranking sorted by descending
score with ties in scene order. ``k = 60`` is the default of Cormack, Clarke and Buettcher (2009), "Reciprocal Rank
Fusion outperforms Condorcet and individual rank learning methods"; the paper does not state its k.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._baselines import finish
from frame_retrieval.methods.base import RankResult, TrainingData, check_is_fitted
from frame_retrieval.methods.registry import ZERO_SHOT, register
from frame_retrieval.methods.zs_caption import ZeroShotCaption
from frame_retrieval.methods.zs_visual import ZeroShotVisual

logger = logging.getLogger(__name__)

#: The RRF constant (Cormack et al. 2009).
RRF_K = 60


def ranks_of(scores: np.ndarray) -> np.ndarray:
    """1-based rank of every row of ``scores`` ``[n]`` (descending score, ties by row order): ``[n]`` int64."""
    s = np.asarray(scores, dtype=np.float64)
    order = np.argsort(-s, kind="stable")
    ranks = np.empty(len(s), dtype=np.int64)
    ranks[order] = np.arange(1, len(s) + 1)
    return ranks


def rrf(score_lists: list[np.ndarray], k: float = RRF_K) -> np.ndarray:
    """Reciprocal rank fusion: ``[n]`` float64, sum over the lists of ``1 / (k + rank)``.

    Args:
        score_lists: one ``[n]`` score array per ranking (higher is better).
        k: the RRF constant (> 0).
    """
    if k <= 0:
        raise ValueError(f"The RRF constant k must be > 0; got {k!r}.")
    if not score_lists:
        raise ValueError("rrf() needs at least one ranking.")
    out = np.zeros(len(score_lists[0]), dtype=np.float64)
    for s in score_lists:
        if len(s) != len(out):
            raise ValueError(f"All rankings must score the same {len(out)} objects; got one of length {len(s)}.")
        out += 1.0 / (k + ranks_of(s))
    return out


class ZeroShotVisualCaption:
    """Fuse the ZS-Visual and ZS-Caption rankings by reciprocal rank fusion."""

    name = "zs-vc"
    needs = frozenset({"visual", "text", "visual_text_encoder", "text_encoder"})

    def __init__(self, k: float = RRF_K) -> None:
        self.k = k

    def fit(self, train: TrainingData) -> ZeroShotVisualCaption:
        """Fit both zero-shot parts (records the encoders, encodes the protocol's query forms)."""
        if isinstance(self.k, bool) or not isinstance(self.k, int | float) or not self.k > 0:
            raise ValueError(f"zs-vc: k must be a number > 0 (default {RRF_K}); got {self.k!r}.")
        self.parts_ = (ZeroShotVisual().fit(train), ZeroShotCaption().fit(train))
        return self

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        check_is_fitted(self, "parts_")
        encoded = [p.encode(query) for p in self.parts_]
        decompose_ms = sum(ms for _, ms in encoded)
        t1 = time.perf_counter()
        fused = rrf([p.score(scene, q) for p, (q, _) in zip(self.parts_, encoded, strict=True)], self.k)
        return finish(scene.object_ids, fused, decompose_ms, t1)


register("zs-vc", ZeroShotVisualCaption, ZERO_SHOT, "ZS-V+C",
         f"reciprocal rank fusion (k={RRF_K}) of the ZS-Visual and ZS-Caption rankings",
         needs=ZeroShotVisualCaption.needs, input_kind="visual")

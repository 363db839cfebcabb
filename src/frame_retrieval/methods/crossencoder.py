"""CrossEncoder: a task-tuned joint relevance baseline (paper appendix B, "CrossEncoder").

* Input: the concatenation [frozen query embedding (``"text_encoder"``, l2-normalised); frozen object feature
  (the scene's ``"visual"`` array by default, l2-normalised)].
* MLP ``d_q + d_obj -> 512 -> 256 -> 1``, ReLU and dropout 0.3 after each hidden layer; the output is the
  relevance logit, trained with binary cross-entropy.
* The same training units, sampling and schedule as BiEncoder (see :mod:`frame_retrieval.methods.biencoder`):
  Adam (lr 1e-3, weight decay 5e-4), cosine schedule, 60 epochs, batch 1024, final-epoch weights.
* Inference in numpy. The first layer is split exactly as ``W1 = [W1_q; W1_o]``, so
  ``h1 = relu(x_o W1_o + (e_q W1_q + b1))``: the object half ``x_o W1_o`` is cached per scene and the query half is
  computed once per query; the rest of the MLP runs per (query, object). This changes no score, only the cost.

``object_array="text"`` gives ``crossencoder-t`` (object side = caption embedding).
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._baselines import SceneCache, finish, l2_rows, mlp_forward, object_array
from frame_retrieval.methods._learned import LearnedBaseline, register_pair
from frame_retrieval.methods.base import RankResult, TrainingData, check_is_fitted

logger = logging.getLogger(__name__)

#: Hidden widths (paper: d_q + d_obj -> 512 -> 256 -> 1).
HIDDEN_DIMS: tuple[int, ...] = (512, 256)


class CrossEncoder(LearnedBaseline):
    """An MLP scoring the concatenation of the frozen query and object embeddings.

    Args: as :class:`~frame_retrieval.methods._learned.LearnedBaseline` (``object_array="text"`` is
    CrossEncoder-T).
    """

    base_name = "crossencoder"

    def fit(self, train: TrainingData) -> CrossEncoder:
        """Train the MLP on the protocol's training units (the BiEncoder's data and schedule)."""
        from frame_retrieval.methods._torch_utils import export_mlp, mlp, torch_session, train_loop

        cfg, queries, data = self.training_data(train)
        d_q, d_o = int(data.Q.shape[1]), int(data.X.shape[1])
        with torch_session(cfg.seed, cfg.threads) as torch:
            net = mlp(torch, (d_q + d_o, *HIDDEN_DIMS, 1), cfg.dropout)

            def logits(q: Any, x: Any) -> Any:
                return net(torch.cat([q, x], dim=1)).squeeze(1)

            self.losses_ = train_loop(net, logits, data, cfg, desc=self.name, progress=train.config.progress)
            layers = export_mlp(net)
        w1, b1 = layers[0]
        self.query_w1_ = np.ascontiguousarray(w1[:d_q])
        self.object_w1_ = np.ascontiguousarray(w1[d_q:])
        self.b1_ = b1
        self.head_layers_ = layers[1:]
        self.epochs_ = cfg.epochs
        self.object_dim_ = d_o
        self.queries_ = queries
        self._object_half = SceneCache(lambda a: l2_rows(a) @ self.object_w1_)
        return self

    def query_half(self, query: str) -> tuple[np.ndarray, float]:
        """(``e_q W1_q + b1`` ``[512]``, query encoding + projection ms)."""
        check_is_fitted(self, "query_w1_")
        t0 = time.perf_counter()
        e, enc_ms = self.queries_.get(query)
        h = e @ self.query_w1_ + self.b1_
        return h, enc_ms + (time.perf_counter() - t0) * 1000.0

    def scores(self, scene: Scene, h_q: np.ndarray) -> np.ndarray:
        """``[n_objects]`` relevance logits of the scene's objects for a query half ``h_q`` ``[512]``."""
        check_is_fitted(self, "object_w1_")
        H = self._object_half.get(scene.scene_id, object_array(scene, self.object_array, self.name, self.object_dim_))
        h1 = np.maximum(H + h_q, 0.0)
        out: np.ndarray = mlp_forward(h1, self.head_layers_)[:, 0]
        return out

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        h_q, decompose_ms = self.query_half(query)
        t1 = time.perf_counter()
        return finish(scene.object_ids, self.scores(scene, h_q), decompose_ms, t1)


register_pair(CrossEncoder, "CrossEncoder", "MLP on [frozen query embedding; visual embedding] -> relevance logit, trained with BCE (60 epochs)")

"""BiEncoder: a task-tuned two-tower retrieval baseline (paper appendix B, "BiEncoder").

* Query tower: the frozen ``"text_encoder"`` embedding (l2-normalised), then a learnable MLP g_q
  ``d_q -> 512 -> 256 -> 256``.
* Object tower: the frozen object feature (the scene's ``"visual"`` array by default, l2-normalised), then a
  learnable MLP g_o ``d_obj -> 512 -> 256 -> 256``. ReLU and dropout 0.3 after each hidden layer in both.
* score(o, q) = cos(g_o(x_o), g_q(e_q)); trained with binary cross-entropy on the logit ``10 * score``.
* Training data per epoch (see :func:`frame_retrieval.methods._baselines.sample_epoch`): for each seen-composition
  x train-scene unit of the asset-disjoint pool, every positive, at most 4 near-miss and at most 4 random
  non-positive negatives, and one frozen query form drawn per unit.
* Adam (lr 1e-3, weight decay 5e-4), cosine schedule, 60 epochs, batch 1024, final-epoch weights.
* Inference in numpy: the projected, normalised object vectors are cached per scene; a query costs one encoding,
  one query projection and one matrix-vector product.

``object_array="text"`` gives ``biencoder-t``: the object tower reads the caption embedding instead (text-only
memories).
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

#: Hidden and output widths of both towers (paper: d_in -> 512 -> 256 -> 256).
TOWER_DIMS: tuple[int, ...] = (512, 256, 256)
#: The cosine is scaled by this before the sigmoid in training (paper: BCE on 10 * score).
LOGIT_SCALE = 10.0


class BiEncoder(LearnedBaseline):
    """Two MLP towers over frozen query and object embeddings, ranked by cosine.

    Args: as :class:`~frame_retrieval.methods._learned.LearnedBaseline` (``object_array="text"`` is BiEncoder-T).
    """

    base_name = "biencoder"

    def fit(self, train: TrainingData) -> BiEncoder:
        """Train both towers on the protocol's training units (see the module docstring)."""
        from frame_retrieval.methods._torch_utils import export_mlp, mlp, torch_session, train_loop

        cfg, queries, data = self.training_data(train)
        with torch_session(cfg.seed, cfg.threads) as torch:
            g_q = mlp(torch, (data.Q.shape[1], *TOWER_DIMS), cfg.dropout)
            g_o = mlp(torch, (data.X.shape[1], *TOWER_DIMS), cfg.dropout)
            model = torch.nn.ModuleList([g_q, g_o])
            normalize = torch.nn.functional.normalize

            def logits(q: Any, x: Any) -> Any:
                return LOGIT_SCALE * (normalize(g_q(q), dim=1) * normalize(g_o(x), dim=1)).sum(dim=1)

            self.losses_ = train_loop(model, logits, data, cfg, desc=self.name, progress=train.config.progress)
            self.query_layers_ = export_mlp(g_q)
            self.object_layers_ = export_mlp(g_o)
        self.epochs_ = cfg.epochs
        self.object_dim_ = int(data.X.shape[1])
        self.queries_ = queries
        self._projected = SceneCache(lambda a: l2_rows(mlp_forward(l2_rows(a), self.object_layers_)))
        self._query_memo: dict[str, np.ndarray] = {}
        return self

    def project_query(self, query: str) -> tuple[np.ndarray, float]:
        """(projected, normalised query vector ``[256]``, query encoding + projection ms)."""
        check_is_fitted(self, "query_layers_")
        t0 = time.perf_counter()
        e, enc_ms = self.queries_.get(query)
        v = self._query_memo.get(query)
        if v is None:
            v = l2_rows(mlp_forward(e[None, :], self.query_layers_))[0]
            self._query_memo[query] = v
        return v, enc_ms + (time.perf_counter() - t0) * 1000.0

    def object_vectors(self, scene: Scene) -> np.ndarray:
        """``[n_objects, 256]`` projected, normalised object vectors of ``scene`` (cached per scene)."""
        check_is_fitted(self, "object_layers_")
        return self._projected.get(scene.scene_id, object_array(scene, self.object_array, self.name, self.object_dim_))

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        v, decompose_ms = self.project_query(query)
        t1 = time.perf_counter()
        return finish(scene.object_ids, self.object_vectors(scene) @ v, decompose_ms, t1)


register_pair(BiEncoder, "BiEncoder", "two MLP towers on frozen query and visual embeddings, cosine, trained with BCE (60 epochs)")

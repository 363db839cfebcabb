"""ZS-Caption: zero-shot query-caption cosine (paper section 5.1; BGE-large in the paper).

score(o, q) = cos(E(q), e_text(o)), where E is the ``"text_encoder"`` resource and ``e_text`` the scene's
``"text"`` array (caption embeddings). Both must come from the same encoder: a scene whose ``meta["text_encoder"]``
names another encoder, or whose array has another width, is refused with an error.
No training: ``fit`` records the encoder and encodes the protocol's query forms once.
"""

from __future__ import annotations

import logging

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._baselines import CosineZeroShot, check_text_space
from frame_retrieval.methods.registry import ZERO_SHOT, register

logger = logging.getLogger(__name__)


class ZeroShotCaption(CosineZeroShot):
    """Rank objects by the cosine between the query's and their caption's sentence embeddings."""

    name = "zs-caption"
    needs = frozenset({"text", "text_encoder"})
    array = "text"
    encoder_resource = "text_encoder"

    def check_scene(self, scene: Scene) -> np.ndarray:
        check_text_space(scene, self.queries_.encoder, self.name)
        return super().check_scene(scene)


register("zs-caption", ZeroShotCaption, ZERO_SHOT, "ZS-Caption",
         "zero-shot cosine between the query's and each object caption's sentence embedding",
         needs=ZeroShotCaption.needs, input_kind="caption")

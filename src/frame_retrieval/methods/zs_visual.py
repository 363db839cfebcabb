"""ZS-Visual: zero-shot text-to-image cosine (paper section 5.1; SigLIP in the paper).

score(o, q) = cos(T(q), l2norm(e_vis(o))), where T is the ``"visual_text_encoder"`` resource: a text tower into
the visual embedding space (the embedded world's simulated text tower, or SigLIP's text tower on real data).
No training: ``fit`` records the encoder and encodes the protocol's query forms once.
"""

from __future__ import annotations

import logging

from frame_retrieval.methods._baselines import CosineZeroShot
from frame_retrieval.methods.registry import ZERO_SHOT, register

logger = logging.getLogger(__name__)


class ZeroShotVisual(CosineZeroShot):
    """Rank objects by the cosine between the query's visual-space text embedding and their visual embedding."""

    name = "zs-visual"
    needs = frozenset({"visual", "visual_text_encoder"})
    array = "visual"
    encoder_resource = "visual_text_encoder"


register("zs-visual", ZeroShotVisual, ZERO_SHOT, "ZS-Visual",
         "zero-shot cosine between the query's visual-space text embedding and each object's visual embedding",
         needs=ZeroShotVisual.needs, input_kind="visual")

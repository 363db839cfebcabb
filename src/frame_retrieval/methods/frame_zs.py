"""FRAME-ZS: FRAME's decomposition and score rule with zero-shot attribute scores (paper appendix B,
"FRAME-ZS attribute prompts").

Per attribute ``a`` a deterministic, family-dependent template prompt ``tau(a)`` is embedded once with the
``"visual_text_encoder"`` (SigLIP's text tower in the paper; the simulated text tower on the embedded world):

=====================================  ==========================================  ===============================
family                                 template                                    example
=====================================  ==========================================  ===============================
fine category                          ``a photo of a/an <category>``              ``a photo of a chest of drawers``
super category                         the singular object noun                    ``storage furniture``
material                               ``a photo of an object made of <material>`` ``a photo of an object made of wood``
size, roughness, metallicity,          ``a photo of a/an <attribute> object``      ``a photo of a glossy object``
articulatability
=====================================  ==========================================  ===============================

The category nouns are the vocabulary's head nouns (:data:`frame_retrieval.vocab.HEAD_NOUNS`, the plain name of
each category); the plural ``shelves`` takes no article. No room prompt is used.

score(o, q) = sum_a w_a s_a(o) / sum_a w_a with s_a(o) = cos(l2norm(e_vis(o)), T(tau(a))), exactly FRAME's rule
(:func:`frame_retrieval.retrieval.score_objects`), including our negation extension (an excluded attribute counts
as ``1 - s_a``). A query the decomposer finds nothing in (no weight, no exclusion) gets all-zero scores, so the
objects come back in scene order; FRAME's own answer says "nothing recognised" instead, but a benchmark ranking
must list every object.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods._baselines import SceneCache, finish, l2_rows, object_array, resource
from frame_retrieval.methods.base import RankResult, TrainingData, check_is_fitted
from frame_retrieval.methods.registry import ATTRIBUTE_COMPOSITIONAL, register
from frame_retrieval.retrieval import score_objects
from frame_retrieval.vocab import ATTRIBUTES, FAMILY_OF, HEAD_NOUNS

logger = logging.getLogger(__name__)

PROPERTY_TEMPLATE_FAMILIES = ("size", "roughness", "metallicity", "articulatability")


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def _property_word(attribute: str) -> str:
    """``size_small`` -> ``small``, ``roughness_glossy`` -> ``glossy``, ``metallic`` -> ``metallic``."""
    head, _, rest = attribute.partition("_")
    return (rest or head).replace("_", " ")


def attribute_prompt(attribute: str) -> str:
    """The template prompt ``tau(a)`` of a vocabulary attribute (see the module docstring)."""
    family = FAMILY_OF.get(attribute)
    if family is None:
        raise ValueError(
            f"{attribute!r} is not a vocabulary attribute; FRAME-ZS has prompts for the 47 attributes only."
        )
    if family == "fine_category":
        noun = HEAD_NOUNS[attribute]
        if noun.kind == "plural":
            return f"a photo of {noun.text}"
        return f"a photo of {_article(noun.text)} {noun.text}"
    if family == "super_category":
        return HEAD_NOUNS[attribute].text
    if family == "material":
        return f"a photo of an object made of {_property_word(attribute)}"
    if family in PROPERTY_TEMPLATE_FAMILIES:
        word = _property_word(attribute)
        return f"a photo of {_article(word)} {word} object"
    raise ValueError(f"No FRAME-ZS template for attribute family {family!r} (attribute {attribute!r}).")


#: attribute -> its FRAME-ZS prompt, in vocabulary order.
ATTRIBUTE_PROMPTS: dict[str, str] = {a: attribute_prompt(a) for a in ATTRIBUTES}


class FrameZeroShot:
    """FRAME's decomposition and weighted-average rule over zero-shot prompt-cosine attribute scores."""

    name = "frame-zs"
    needs = frozenset({"visual", "visual_text_encoder", "decomposer"})

    def __init__(self) -> None:
        pass

    def fit(self, train: TrainingData) -> FrameZeroShot:
        """Embed the 47 attribute prompts with the visual text encoder and record the decomposer (no training)."""
        encoder = resource(train, "visual_text_encoder", self.name)
        self.decomposer_ = resource(train, "decomposer", self.name)
        prompts = list(ATTRIBUTE_PROMPTS.values())
        vecs = l2_rows(np.asarray(encoder.encode(prompts), dtype=np.float32))
        if vecs.shape != (len(prompts), int(encoder.dim)):
            raise ValueError(
                f"frame-zs: the visual text encoder returned shape {list(vecs.shape)} for {len(prompts)} prompts; "
                f"expected [{len(prompts)}, {encoder.dim}]."
            )
        self.prompt_vectors_ = vecs
        self.columns_ = tuple(ATTRIBUTE_PROMPTS)
        self._col = {a: j for j, a in enumerate(self.columns_)}
        self._objects = SceneCache(l2_rows)
        return self

    def attribute_scores(self, scene: Scene, attributes: tuple[str, ...]) -> np.ndarray:
        """``[n_objects, len(attributes)]`` cosines between the objects' visual embeddings and the prompts."""
        check_is_fitted(self, "prompt_vectors_")
        dim = self.prompt_vectors_.shape[1]
        V = self._objects.get(scene.scene_id, object_array(scene, "visual", self.name, dim))
        P = self.prompt_vectors_[[self._col[a] for a in attributes]]
        out: np.ndarray = V @ P.T
        return out

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        check_is_fitted(self, "prompt_vectors_")
        t0 = time.perf_counter()
        dec: Any = self.decomposer_.decompose(query)
        decompose_ms = (time.perf_counter() - t0) * 1000.0
        t1 = time.perf_counter()
        attrs = tuple(a for a in (*dec.weights, *dec.exclusions) if a in self._col)
        attrs = tuple(dict.fromkeys(attrs))
        if not attrs:
            return finish(scene.object_ids, np.zeros(scene.n_objects), decompose_ms, t1)
        scores = score_objects(self.attribute_scores(scene, attrs), attrs, dec)
        return finish(scene.object_ids, scores, decompose_ms, t1)


register("frame-zs", FrameZeroShot, ATTRIBUTE_COMPOSITIONAL, "FRAME-ZS",
         "FRAME decomposition and score rule with zero-shot prompt-cosine attribute scores",
         needs=FrameZeroShot.needs, input_kind="visual")

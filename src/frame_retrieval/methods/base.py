"""The ``Retriever`` protocol every benchmark method implements, with scikit-learn manners.

A method is a small class (one module per method under :mod:`frame_retrieval.methods`):

* ``__init__`` only stores parameters; learned state goes in attributes ending in ``_`` (``probes_``, ``model_``);
* ``fit(train)`` learns from the training pool and seen compositions and returns ``self``
  (zero-shot methods fit trivially: they record the encoder and return ``self``);
* ``rank(scene, query, composition)`` ranks *every* object of ``scene`` for one query, best first;
* using a method before ``fit`` raises :class:`NotFittedError`.

``needs`` names what a method reads, so the harness can skip a method with a stated reason when a memory lacks
it (a text-only memory has no ``"visual"`` array). Scene arrays use their array names (``"visual"``, ``"text"``);
other resources use the names in :data:`RESOURCE_NEEDS`.

Example::

    class Random:
        name = "random"
        needs = frozenset()

        def __init__(self, seed: int = 0) -> None:
            self.seed = seed

        def fit(self, train: TrainingData) -> Random:
            self.rng_ = np.random.default_rng(self.seed)
            return self

        def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
            check_is_fitted(self, "rng_")
            return RankResult.from_scores(scene.object_ids, self.rng_.random(scene.n_objects))
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, Self, runtime_checkable

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods.settings import FitSettings, Resources

logger = logging.getLogger(__name__)

#: Scene arrays a method may read (``Scene.arrays`` names).
ARRAY_NEEDS: frozenset[str] = frozenset({"visual", "text"})
#: Resources outside the scene a method may need: an LLM endpoint, the configured query text encoder, trained probes.
RESOURCE_NEEDS: frozenset[str] = frozenset({"llm", "text_encoder", "visual_text_encoder", "decomposer", "probes"})


class NotFittedError(ValueError, AttributeError):
    """Raised when a method is used before ``fit`` (as scikit-learn's ``NotFittedError``)."""


@dataclass
class TrainingData:
    """What ``Retriever.fit`` receives: the protocol's training side, the run's settings and shared resources.

    Attributes:
        protocol: the loaded benchmark protocol (``frame_retrieval.protocol.Protocol``): splits, pairs, queries.
        store: the scene memory store (``frame_retrieval.memory.store.MemoryStore``) the protocol was built on.
        train_pool: the asset-disjoint training objects, as ``(scene_id, object_id)`` pairs.
        seen_compositions: names of the seen compositions (training and validation only).
        query_forms: composition name -> its frozen training query forms.
        seed: the seed every stochastic part of ``fit`` must derive from (same seed, same result).
        config: the run-wide :class:`~frame_retrieval.methods.settings.FitSettings` (epochs override for
            ``--quick`` or ``--epochs``, progress, threads); a plain mapping is converted (unknown keys fail).
        resources: the :class:`~frame_retrieval.methods.settings.Resources` built once by the harness
            (``text_encoder``, ``visual_text_encoder``, ``decomposer``, ``llm``, ``probes_dir``); a plain mapping
            is converted (unknown keys fail). A method reads only the ones in its ``needs``.

    A setting a method also takes as an argument (``epochs``) follows the precedence of
    :mod:`frame_retrieval.methods.settings`: the method's argument, then the run setting, then the default.
    """

    protocol: Any = None
    store: Any = None
    train_pool: Sequence[tuple[str, str]] = ()
    seen_compositions: tuple[str, ...] = ()
    query_forms: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    seed: int = 0
    config: FitSettings = field(default_factory=FitSettings)
    resources: Resources = field(default_factory=Resources)

    def __post_init__(self) -> None:
        if not isinstance(self.config, FitSettings):
            self.config = FitSettings.from_mapping(self.config)
        if not isinstance(self.resources, Resources):
            self.resources = Resources.from_mapping(self.resources)


@dataclass
class RankResult:
    """One ranking of all objects of a scene.

    Attributes:
        object_ids: every object id of the scene, best first (a full ranking, each id once).
        scores: ``[n_objects]`` float, ``scores[i]`` is the score of ``object_ids[i]`` (non-increasing).
        decompose_ms: wall-clock time spent on the query alone (decomposition, query encoding), in ms.
        score_ms: wall-clock time spent scoring and sorting the scene's objects, in ms.
    """

    object_ids: list[str]
    scores: np.ndarray
    decompose_ms: float = 0.0
    score_ms: float = 0.0

    def __post_init__(self) -> None:
        self.scores = np.asarray(self.scores)
        if self.scores.ndim != 1 or self.scores.shape[0] != len(self.object_ids):
            raise ValueError(
                f"RankResult.scores must have shape [n_objects] = [{len(self.object_ids)}] (one per ranked id); "
                f"got shape {list(self.scores.shape)}."
            )

    @classmethod
    def from_scores(
        cls,
        object_ids: Sequence[str],
        scores: np.ndarray,
        decompose_ms: float = 0.0,
        score_ms: float = 0.0,
    ) -> RankResult:
        """Sort objects by descending score; ties keep the given (scene) order, so the result is deterministic.

        Args:
            object_ids: ids in scene order, ``[n_objects]``.
            scores: ``[n_objects]`` scores aligned with ``object_ids`` (higher is better, finite).
        """
        s = np.asarray(scores, dtype=np.float64)
        if s.ndim != 1 or s.shape[0] != len(object_ids):
            raise ValueError(f"scores must have shape [{len(object_ids)}]; got {list(s.shape)}.")
        if not np.all(np.isfinite(s)):
            raise ValueError("scores contain NaN or inf; a method must return finite scores for every object.")
        order = np.argsort(-s, kind="stable")
        return cls([object_ids[i] for i in order], s[order], decompose_ms, score_ms)


@runtime_checkable
class Retriever(Protocol):
    """A benchmark method: fit on the training pool, rank a scene's objects for a query.

    Attributes:
        name: the registry name (``"frame-vis"``).
        needs: scene arrays (:data:`ARRAY_NEEDS`) and resources (:data:`RESOURCE_NEEDS`) the method reads.
    """

    name: str
    needs: frozenset[str]

    def fit(self, train: TrainingData) -> Self:
        """Learn from ``train`` (the training pool and seen compositions only) and return ``self``."""
        ...

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        """Rank every object of ``scene`` for ``query``, best first.

        ``composition`` is the protocol's composition name; only analysis methods (oracle decomposition) may
        read it, every other method must rank from ``query`` alone. Raises :class:`NotFittedError` before ``fit``.
        """
        ...


def check_is_fitted(method: object, attributes: str | Sequence[str] | None = None) -> None:
    """Raise :class:`NotFittedError` unless ``method`` has been fitted.

    Args:
        method: the method instance.
        attributes: learned attribute name(s) that ``fit`` sets; default: any public attribute ending in ``_``.
    """
    if attributes is None:
        fitted = any(k.endswith("_") and not k.startswith("_") for k in vars(method))
    else:
        names = [attributes] if isinstance(attributes, str) else list(attributes)
        fitted = all(getattr(method, a, None) is not None for a in names)
    if not fitted:
        label = getattr(method, "name", type(method).__name__)
        raise NotFittedError(
            f"Method {label!r} is not fitted yet. Call .fit(train) before .rank(...) "
            f"(fit returns the method, so `get_method({label!r}).fit(train)` works)."
        )


def unmet_needs(method: Retriever, scene: Scene, resources: frozenset[str] | set[str] = frozenset()) -> set[str]:
    """The needs of ``method`` that neither ``scene``'s arrays nor the available ``resources`` provide."""
    have = set(scene.arrays) | set(resources)
    return {n for n in method.needs if n not in have}


__all__ = [
    "ARRAY_NEEDS",
    "RESOURCE_NEEDS",
    "NotFittedError",
    "RankResult",
    "Retriever",
    "TrainingData",
    "check_is_fitted",
    "unmet_needs",
]

"""What BiEncoder and CrossEncoder share: constructor parameters, the training schedule of a fit, its data.

Both learned baselines (paper appendix B) take the same parameters, train on the same units of the asset-disjoint
pool with the same schedule (:mod:`frame_retrieval.methods._torch_utils`) and encode queries the same way; each
subclass of :class:`LearnedBaseline` adds only its network (``fit``) and its numpy inference (``rank``).
"""

from __future__ import annotations

from typing import Any, ClassVar

from frame_retrieval.methods._baselines import (
    QueryEmbeddings,
    TrainingUnits,
    collect_units,
    protocol_query_texts,
    resource,
)
from frame_retrieval.methods._torch_utils import TrainConfig
from frame_retrieval.methods.base import TrainingData
from frame_retrieval.methods.registry import LEARNED_EMBEDDING, register

#: Scene arrays a learned baseline's object side may read.
OBJECT_ARRAYS = ("visual", "text")


class LearnedBaseline:
    """Common parameters and fit preparation of the learned baselines.

    Args:
        object_array: the object-side scene array, ``"visual"`` (the paper's method) or ``"text"`` (the ``-t``
            variant for text-only memories).
        epochs: training epochs; None (default) takes the run's setting (``--epochs``, ``--quick``), else the
            paper's 60 (:class:`~frame_retrieval.methods._torch_utils.TrainConfig`). A value given here wins over
            the run's (see :mod:`frame_retrieval.methods.settings`).
        batch_size, lr, weight_decay, dropout: the paper's schedule.
    """

    #: registry name of the visual variant; the text variant is ``<base_name>-t``.
    base_name: ClassVar[str] = ""

    def __init__(
        self,
        object_array: str = "visual",
        epochs: int | None = None,
        batch_size: int = TrainConfig.batch_size,
        lr: float = TrainConfig.lr,
        weight_decay: float = TrainConfig.weight_decay,
        dropout: float = TrainConfig.dropout,
    ) -> None:
        if object_array not in OBJECT_ARRAYS:
            raise ValueError(
                f"{self.base_name}: object_array must be one of {', '.join(OBJECT_ARRAYS)}; got {object_array!r}."
            )
        self.object_array = object_array
        self.epochs = epochs
        self.batch_size = batch_size
        self.lr = lr
        self.weight_decay = weight_decay
        self.dropout = dropout
        self.name = self.base_name if object_array == "visual" else f"{self.base_name}-t"
        self.needs = frozenset({object_array, "text_encoder"})

    def train_config(self, train: TrainingData) -> TrainConfig:
        """The schedule of this fit: the method's parameters, the run's epochs (by precedence), seed, threads."""
        return TrainConfig(
            epochs=train.config.epochs_for(self.epochs, TrainConfig.epochs, self.name),
            batch_size=self.batch_size,
            lr=self.lr,
            weight_decay=self.weight_decay,
            dropout=self.dropout,
            seed=int(train.seed),
            threads=train.config.threads,
        )

    def training_data(self, train: TrainingData) -> tuple[TrainConfig, QueryEmbeddings, TrainingUnits]:
        """(schedule, query embeddings warmed with the protocol's query forms, training units)."""
        cfg = self.train_config(train)
        queries = QueryEmbeddings(resource(train, "text_encoder", self.name))
        queries.warm(protocol_query_texts(train))
        return cfg, queries, collect_units(train, self.object_array, queries, self.name)


def register_pair(cls: Any, paper_name: str, description: str) -> None:
    """Register a learned baseline (a subclass of :class:`LearnedBaseline` with ``fit`` and ``rank``; object side
    ``"visual"``) and its text-only variant ``<base_name>-t`` (object side ``"text"``)."""

    def text_variant(**kwargs: Any) -> Any:
        return cls(object_array="text", **kwargs)

    text_variant.__doc__ = f"{paper_name} with the caption embedding as the object side (text-only memories)."
    register(cls.base_name, cls, LEARNED_EMBEDDING, paper_name, description,
             needs=frozenset({"visual", "text_encoder"}), input_kind="visual")
    register(f"{cls.base_name}-t", text_variant, LEARNED_EMBEDDING, f"{paper_name}-T",
             f"{paper_name} with the caption embedding as the object side (text-only memories)",
             needs=frozenset({"text", "text_encoder"}), input_kind="text-only")


__all__ = ["OBJECT_ARRAYS", "LearnedBaseline", "register_pair"]

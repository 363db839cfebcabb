"""The benchmark: metrics (:mod:`.metrics`), result files (:mod:`.results`), reports (:mod:`.report`, :mod:`.plots`).

The harness that runs methods lives beside them; this package's ``__init__`` imports only numpy-level modules, so
``import frame_retrieval.bench`` stays light (matplotlib loads when a report draws its plots).
"""

from __future__ import annotations

from frame_retrieval.bench.metrics import (
    METRIC_NAMES,
    average_precision,
    hit_at_k,
    metrics_from_ranks,
    precision_at_1,
    reciprocal_rank,
    summarize,
)
from frame_retrieval.bench.results import (
    PairRow,
    ResultFile,
    ResultMeta,
    load_result,
    load_results,
    make_row,
    missing,
    save_result,
)

__all__ = [
    "METRIC_NAMES",
    "PairRow",
    "ResultFile",
    "ResultMeta",
    "average_precision",
    "hit_at_k",
    "load_result",
    "load_results",
    "make_row",
    "metrics_from_ranks",
    "missing",
    "precision_at_1",
    "reciprocal_rank",
    "save_result",
    "summarize",
]

"""Ranking metrics of the paper (section 5.1, "Evaluation metrics") as pure functions.

For one query-scene pair a method returns a full ranking ``R = (r_1, ..., r_|O_s|)`` of the scene's objects,
evaluated against the ground-truth set ``G(q, s)`` of targets:

* ``P@1   = 1[r_1 in G]``
* ``Hit@k = 1[exists i <= k: r_i in G]`` (the paper reports k = 5)
* ``RR    = 1 / min{i : r_i in G}``
* ``AP    = (1/|G|) * sum_{i=1}^{|O_s|} Prec@i * 1[r_i in G]``, with ``Prec@i = (1/i) sum_{j<=i} 1[r_j in G]``

Each function comes in two forms: from a ranking (``ranked_ids`` best first, ``relevant`` the target ids), and
from the 1-based ranks of the targets (:func:`metrics_from_ranks`), which is what result files store
(:mod:`frame_retrieval.bench.results`): the ranks of all targets determine all four metrics exactly.
A target that is absent from the ranking contributes nothing (it counts in ``|G|``, as if ranked last-plus-one);
the paper's rankings are full, so every target has a rank.

Rankings are lists, so ties cannot occur: the method that produced the list has already broken them.
Values here are fractions in [0, 1]; :func:`summarize` averages over pairs and reports percent.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

#: The metric names of the paper's main table, in its column order.
METRIC_NAMES: tuple[str, ...] = ("P@1", "Hit@5", "MRR", "mAP")


def _check_ranking(ranked_ids: Sequence[str], relevant: Collection[str]) -> None:
    if len(relevant) == 0:
        raise ValueError(
            "The relevant (target) set is empty; the metrics are undefined for a pair without targets. "
            "The protocol keeps only pairs with at least one target: drop this pair."
        )
    if len(set(ranked_ids)) != len(ranked_ids):
        seen: set[str] = set()
        dup = ""
        for oid in ranked_ids:
            if oid in seen:
                dup = oid
                break
            seen.add(oid)
        raise ValueError(f"The ranking lists object {dup!r} more than once; a ranking must list each object once.")


def target_ranks(ranked_ids: Sequence[str], relevant: Collection[str]) -> list[int]:
    """1-based ranks of the targets that appear in ``ranked_ids``, sorted ascending.

    Args:
        ranked_ids: object ids, best first, each at most once.
        relevant: the target ids ``G`` (non-empty).

    Returns:
        ``[rank_1, ..., rank_m]`` with ``m <= |G|`` (targets absent from the ranking are left out).
    """
    _check_ranking(ranked_ids, relevant)
    rel = set(relevant)
    return [i + 1 for i, oid in enumerate(ranked_ids) if oid in rel]


def _check_ranks(ranks: Sequence[int], n_relevant: int) -> np.ndarray:
    if n_relevant < 1:
        raise ValueError(f"n_relevant must be >= 1 (the number of targets of the pair); got {n_relevant}.")
    r = np.asarray(sorted(int(x) for x in ranks), dtype=np.int64)
    if r.size > n_relevant:
        raise ValueError(f"Got {r.size} target ranks for only {n_relevant} targets; n_relevant must be >= len(ranks).")
    if r.size and r[0] < 1:
        raise ValueError(f"Ranks are 1-based positions (>= 1); got {int(r[0])}.")
    if r.size != np.unique(r).size:
        raise ValueError("Two targets share a rank; ranks must be distinct positions in one ranking.")
    return r


def metrics_from_ranks(ranks: Sequence[int], n_relevant: int | None = None, k: int = 5) -> dict[str, float]:
    """P@1, Hit@k, RR and AP of one pair from the 1-based ranks of its targets.

    Args:
        ranks: ranks of the targets in the full ranking (any order, distinct, >= 1).
        n_relevant: ``|G|``; defaults to ``len(ranks)`` (every target ranked, the paper's full-ranking case).
        k: the cut-off of Hit@k.

    Returns:
        ``{"P@1", "Hit@<k>", "RR", "AP"}`` as fractions in [0, 1].
    """
    n = len(ranks) if n_relevant is None else n_relevant
    r = _check_ranks(ranks, n)
    if r.size == 0:
        return {"P@1": 0.0, f"Hit@{k}": 0.0, "RR": 0.0, "AP": 0.0}
    # The j-th target (1-based, in rank order) sits at rank r_j, where Prec@r_j = j / r_j.
    ap = float(np.sum(np.arange(1, r.size + 1) / r) / n)
    return {
        "P@1": float(r[0] == 1),
        f"Hit@{k}": float(r[0] <= k),
        "RR": float(1.0 / r[0]),
        "AP": ap,
    }


def precision_at_1(ranked_ids: Sequence[str], relevant: Collection[str]) -> float:
    """``1[r_1 in G]``: 1.0 when the top-ranked object is a target, else 0.0."""
    _check_ranking(ranked_ids, relevant)
    return float(len(ranked_ids) > 0 and ranked_ids[0] in set(relevant))


def hit_at_k(ranked_ids: Sequence[str], relevant: Collection[str], k: int = 5) -> float:
    """``1[exists i <= k: r_i in G]``: 1.0 when a target is among the first ``k`` objects."""
    if k < 1:
        raise ValueError(f"k must be a positive integer; got {k}.")
    _check_ranking(ranked_ids, relevant)
    rel = set(relevant)
    return float(any(oid in rel for oid in ranked_ids[:k]))


def reciprocal_rank(ranked_ids: Sequence[str], relevant: Collection[str]) -> float:
    """``1 / min{i : r_i in G}``; 0.0 when no target is ranked."""
    ranks = target_ranks(ranked_ids, relevant)
    return 1.0 / ranks[0] if ranks else 0.0


def average_precision(ranked_ids: Sequence[str], relevant: Collection[str]) -> float:
    """``AP = (1/|G|) sum_i Prec@i * 1[r_i in G]`` over the full ranking (the paper's definition).

    Equals scikit-learn's ``average_precision_score`` when the ranking lists every object (no ties).
    """
    ranks = target_ranks(ranked_ids, relevant)
    return metrics_from_ranks(ranks, n_relevant=len(set(relevant)))["AP"]


def pair_metrics(row: Mapping[str, Any] | Any, k: int = 5) -> dict[str, float]:
    """The metrics of one per-pair row, in [0, 1].

    A row is either a result-file row (keys ``target_ranks`` and optionally ``n_targets``; a
    :class:`~frame_retrieval.bench.results.PairRow` works too), or a ranking (keys ``ranked_ids`` and ``relevant``).
    """
    if not isinstance(row, Mapping) and hasattr(row, "target_ranks"):
        return metrics_from_ranks(row.target_ranks, n_relevant=getattr(row, "n_targets", None), k=k)
    if not isinstance(row, Mapping):
        raise TypeError(f"A per-pair row is a mapping or a PairRow; got {type(row).__name__}.")
    if "target_ranks" in row:
        ranks = row["target_ranks"]
        return metrics_from_ranks(ranks, n_relevant=row.get("n_targets", len(ranks)), k=k)
    if "ranked_ids" in row and "relevant" in row:
        ranks = target_ranks(row["ranked_ids"], row["relevant"])
        return metrics_from_ranks(ranks, n_relevant=len(set(row["relevant"])), k=k)
    raise ValueError(
        f"A per-pair row needs 'target_ranks' (result files) or 'ranked_ids' + 'relevant'; got keys {sorted(row)}."
    )


def summarize(per_pair_rows: Iterable[Mapping[str, Any] | Any]) -> dict[str, float]:
    """Mean P@1, Hit@5, MRR and mAP over pairs, in percent.

    Args:
        per_pair_rows: rows accepted by :func:`pair_metrics` (at least one).

    Returns:
        ``{"P@1": .., "Hit@5": .., "MRR": .., "mAP": ..}`` in percent (0-100).
    """
    values = [pair_metrics(r) for r in per_pair_rows]
    if not values:
        raise ValueError("summarize() needs at least one per-pair row; got none (did the run evaluate any pair?).")
    out = {
        "P@1": float(np.mean([v["P@1"] for v in values])),
        "Hit@5": float(np.mean([v["Hit@5"] for v in values])),
        "MRR": float(np.mean([v["RR"] for v in values])),
        "mAP": float(np.mean([v["AP"] for v in values])),
    }
    return {name: 100.0 * out[name] for name in METRIC_NAMES}


__all__ = [
    "METRIC_NAMES",
    "average_precision",
    "hit_at_k",
    "metrics_from_ranks",
    "pair_metrics",
    "precision_at_1",
    "reciprocal_rank",
    "summarize",
    "target_ranks",
]

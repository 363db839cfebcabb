"""Ranking metrics: hand-computed rankings and a cross-check of AP against scikit-learn."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from frame_retrieval.bench.metrics import (
    METRIC_NAMES,
    average_precision,
    hit_at_k,
    metrics_from_ranks,
    pair_metrics,
    precision_at_1,
    reciprocal_rank,
    summarize,
    target_ranks,
)

RANKING = ["a", "b", "c", "d", "e", "f"]

# (relevant, P@1, Hit@5, RR, AP), each computed by hand from the paper's definitions.
HAND = [
    ({"a"}, 1.0, 1.0, 1.0, 1.0),
    ({"b", "d"}, 0.0, 1.0, 1 / 2, (1 / 2) * (1 / 2 + 2 / 4)),
    ({"a", "c", "f"}, 1.0, 1.0, 1.0, (1 / 3) * (1 / 1 + 2 / 3 + 3 / 6)),
    ({"f"}, 0.0, 0.0, 1 / 6, 1 / 6),
    ({"e", "f"}, 0.0, 1.0, 1 / 5, (1 / 2) * (1 / 5 + 2 / 6)),
    (set(RANKING), 1.0, 1.0, 1.0, 1.0),
]


@pytest.mark.parametrize(("relevant", "p1", "hit5", "rr", "ap"), HAND)
def test_hand_computed_rankings(relevant: set[str], p1: float, hit5: float, rr: float, ap: float) -> None:
    assert precision_at_1(RANKING, relevant) == p1
    assert hit_at_k(RANKING, relevant, k=5) == hit5
    assert reciprocal_rank(RANKING, relevant) == pytest.approx(rr, abs=1e-15)
    assert average_precision(RANKING, relevant) == pytest.approx(ap, abs=1e-15)
    # The rank form (what result files store) gives the same four numbers.
    m = metrics_from_ranks(target_ranks(RANKING, relevant))
    assert (m["P@1"], m["Hit@5"], m["RR"]) == (p1, hit5, pytest.approx(rr, abs=1e-15))
    assert m["AP"] == pytest.approx(ap, abs=1e-15)


def test_hit_at_k_cutoff() -> None:
    assert hit_at_k(RANKING, {"c"}, k=2) == 0.0
    assert hit_at_k(RANKING, {"c"}, k=3) == 1.0
    assert hit_at_k(RANKING, {"f"}, k=1) == 0.0
    with pytest.raises(ValueError, match="positive integer"):
        hit_at_k(RANKING, {"a"}, k=0)


def test_target_absent_from_ranking_counts_in_denominator() -> None:
    # Targets b (rank 2) and z (absent): AP = (1/2) * (1/2); RR from the ranked one.
    assert average_precision(RANKING, {"b", "z"}) == pytest.approx(0.25)
    assert reciprocal_rank(RANKING, {"z"}) == 0.0
    assert metrics_from_ranks([], n_relevant=1) == {"P@1": 0.0, "Hit@5": 0.0, "RR": 0.0, "AP": 0.0}


def test_invalid_inputs_fail_clearly() -> None:
    with pytest.raises(ValueError, match="empty"):
        average_precision(RANKING, set())
    with pytest.raises(ValueError, match="more than once"):
        precision_at_1(["a", "b", "a"], {"a"})
    with pytest.raises(ValueError, match="1-based"):
        metrics_from_ranks([0, 2])
    with pytest.raises(ValueError, match="share a rank"):
        metrics_from_ranks([2, 2], n_relevant=2)
    with pytest.raises(ValueError, match="n_relevant"):
        metrics_from_ranks([1, 2, 3], n_relevant=2)
    with pytest.raises(ValueError, match="target_ranks"):
        pair_metrics({"scene_id": "s"})
    with pytest.raises(ValueError, match="at least one"):
        summarize([])


def test_summarize_in_percent() -> None:
    rows: list[dict[str, Any]] = [
        {"ranked_ids": RANKING, "relevant": {"a"}},  # P1 1, H5 1, RR 1, AP 1
        {"ranked_ids": RANKING, "relevant": {"b", "d"}},  # P1 0, H5 1, RR .5, AP .5
        {"target_ranks": [6], "n_targets": 1},  # P1 0, H5 0, RR 1/6, AP 1/6
        {"target_ranks": [1, 3, 6]},  # P1 1, H5 1, RR 1, AP (1 + 2/3 + 1/2)/3
    ]
    s = summarize(rows)
    assert list(s) == list(METRIC_NAMES)
    assert s["P@1"] == pytest.approx(50.0)
    assert s["Hit@5"] == pytest.approx(75.0)
    assert s["MRR"] == pytest.approx(100 * (1 + 0.5 + 1 / 6 + 1) / 4)
    assert s["mAP"] == pytest.approx(100 * (1 + 0.5 + 1 / 6 + (1 + 2 / 3 + 1 / 2) / 3) / 4)


def test_average_precision_matches_sklearn_on_random_full_rankings() -> None:
    sk = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(0)
    for _ in range(300):
        n = int(rng.integers(1, 150))
        ids = [f"o{i}" for i in rng.permutation(n)]
        n_rel = int(rng.integers(1, n + 1))
        relevant = set(rng.choice(ids, size=n_rel, replace=False).tolist())
        y_true = np.array([oid in relevant for oid in ids], dtype=int)
        y_score = np.arange(n, 0, -1, dtype=float)  # strictly decreasing: the list order, no ties
        # An all-positive ranking has AP 1 (sklearn agrees, with a warning path we skip).
        expected = 1.0 if y_true.sum() == n else float(sk.average_precision_score(y_true, y_score))
        assert average_precision(ids, relevant) == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert metrics_from_ranks(target_ranks(ids, relevant))["AP"] == pytest.approx(expected, rel=1e-12, abs=1e-15)

"""Scoring rules beside the paper's (issue 13): hand-computed values on tiny matrices, calibration, the methods."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from frame_retrieval.methods.frame_rules import RULE_METHODS, method_name
from frame_retrieval.methods.registry import get_method, list_methods
from frame_retrieval.queries.base import Decomposition
from frame_retrieval.retrieval import score_objects
from frame_retrieval.rules import (
    RULES,
    PlattCalibration,
    fit_platt,
    rule_cover,
    rule_geo,
    rule_mean,
    rule_softmin,
    score_with_rule,
)

COLS = ["cat_table", "mat_wood", "mat_metal"]
#: row 0: strong on two terms, failing the third (a near-miss); row 1: moderate on all three (a target).
S = np.array([[0.9, 0.9, 0.1], [0.6, 0.6, 0.6]])
ALL3 = Decomposition(weights={"cat_table": 1.0, "mat_wood": 1.0, "mat_metal": 1.0})
#: "a table, preferably wooden, not metal": hedged weight 0.5 and one exclusion.
HEDGED_NOT = Decomposition(weights={"cat_table": 1.0, "mat_wood": 0.5}, exclusions={"mat_metal": 1.0})


def test_mean_is_the_papers_rule() -> None:
    np.testing.assert_allclose(score_with_rule(S, COLS, ALL3, "mean"), [1.9 / 3, 0.6])
    np.testing.assert_allclose(score_with_rule(S, COLS, HEDGED_NOT, "mean"), score_objects(S, COLS, HEDGED_NOT))


def test_geo_by_hand() -> None:
    got = score_with_rule(S, COLS, ALL3, "geo")
    np.testing.assert_allclose(got, [(0.9 * 0.9 * 0.1) ** (1 / 3), 0.6])
    assert got[1] > got[0]  # the conjunctive rule ranks the all-moderate target above the near-miss; mean does not
    assert score_with_rule(S, COLS, ALL3, "mean")[0] > score_with_rule(S, COLS, ALL3, "mean")[1]


def test_geo_floor_keeps_a_zero_finite() -> None:
    X = np.array([[1.0, 0.0], [0.5, 0.5]])
    w = np.array([1.0, 1.0])
    np.testing.assert_allclose(rule_geo(X, w), [math.sqrt(0.01), 0.5])
    np.testing.assert_allclose(rule_geo(X, w, floor=0.04), [0.2, 0.5])
    with pytest.raises(ValueError, match="floor must be in"):
        rule_geo(X, w, floor=0.0)


def test_softmin_by_hand() -> None:
    got = score_with_rule(S, COLS, ALL3, "softmin")
    want0 = -0.1 * math.log((math.exp(-9) * 2 + math.exp(-1)) / 3)
    np.testing.assert_allclose(got, [want0, 0.6])
    assert abs(want0 - 0.2098) < 1e-3


def test_softmin_limits() -> None:
    X = np.array([[0.2, 0.8, 0.5]])
    w = np.array([1.0, 2.0, 1.0])
    np.testing.assert_allclose(rule_softmin(X, w, tau=1e-3), [0.2], atol=2e-3)  # tau -> 0: the minimum
    np.testing.assert_allclose(rule_softmin(X, w, tau=1e3), rule_mean(X, w), atol=1e-3)  # tau -> inf: the mean
    with pytest.raises(ValueError, match="tau must be positive"):
        rule_softmin(X, w, tau=0.0)


def test_cover_by_hand() -> None:
    X = np.array([[0.9, 0.9, 0.1], [0.6, 0.6, 0.6], [0.5, 0.4, 0.4]])
    w = np.array([1.0, 1.0, 2.0])
    # covered weight share + weighted mean
    np.testing.assert_allclose(rule_cover(X, w), [0.5 + 2.0 / 4, 1.0 + 0.6, 0.25 + 1.7 / 4])


def test_exclusions_and_hedges_enter_every_rule_the_same_way() -> None:
    # row 0 evidence (0.9, 0.9, 1 - 0.1) = 0.9 everywhere; row 1 (0.6, 0.6, 0.4) with weights (1, 0.5, 1)
    assert score_with_rule(S, COLS, HEDGED_NOT, "mean")[1] == pytest.approx((0.6 + 0.3 + 0.4) / 2.5)
    assert score_with_rule(S, COLS, HEDGED_NOT, "geo")[1] == pytest.approx(0.6**0.6 * 0.4**0.4)
    for rule in ("mean", "geo", "softmin"):
        assert score_with_rule(S, COLS, HEDGED_NOT, rule)[0] == pytest.approx(0.9)
    # a hedge lowers the cost of a weak term: row 2 is weak (0.2) on the hedged mat_wood only
    S3 = np.array([[0.9, 0.2, 0.1]])
    firm = Decomposition(weights={"cat_table": 1.0, "mat_wood": 1.0}, exclusions={"mat_metal": 1.0})
    for rule in ("mean", "geo", "softmin"):
        assert score_with_rule(S3, COLS, HEDGED_NOT, rule)[0] > score_with_rule(S3, COLS, firm, rule)[0]


def test_attributes_without_a_column_are_ignored_and_nothing_left_is_an_error() -> None:
    dec = Decomposition(weights={"cat_table": 1.0, "cat_bed": 1.0})
    np.testing.assert_allclose(score_with_rule(S, COLS, dec, "geo"), S[:, 0])
    with pytest.raises(ValueError, match="nothing to score"):
        score_with_rule(S, COLS, Decomposition(weights={"cat_bed": 1.0}), "softmin")
    with pytest.raises(ValueError, match="Unknown scoring rule 'gem'"):
        score_with_rule(S, COLS, ALL3, "gem")


def test_platt_apply_by_hand_and_exclusion_after_calibration() -> None:
    cal = PlattCalibration(params={"cat_table": (2.0, -1.0), "mat_metal": (1.0, 1.0)})
    sig = lambda z: 1 / (1 + math.exp(-z))  # noqa: E731
    got = cal.apply(np.array([[0.5, 0.5, 0.5]]), COLS)
    np.testing.assert_allclose(got, [[sig(-1.0), 0.5, sig(1.0)]])  # mat_wood has no map: left as is
    # calibrated mean for "table, not metal": (sig(-1) + (1 - sig(1))) / 2
    dec = Decomposition(weights={"cat_table": 1.0}, exclusions={"mat_metal": 1.0})
    got_cal = score_with_rule(np.array([[0.5, 0.5, 0.5]]), COLS, dec, "cal", cal)
    np.testing.assert_allclose(got_cal, [(sig(-1.0) + 1 - sig(1.0)) / 2])
    with pytest.raises(ValueError, match="calibrates the probes first"):
        score_with_rule(S, COLS, dec, "calgeo")


def test_platt_fit_recovers_a_known_map_and_is_monotone() -> None:
    rng = np.random.default_rng(0)
    z = rng.normal(size=20000)
    y = rng.random(20000) < 1 / (1 + np.exp(-(2.0 * z - 1.0)))
    a, b = fit_platt(1 / (1 + np.exp(-z)), y)
    assert a == pytest.approx(2.0, abs=0.15)
    assert b == pytest.approx(-1.0, abs=0.15)
    cal = PlattCalibration(params={"cat_table": (a, b)})
    s = np.sort(rng.random(50))[:, None]
    assert np.all(np.diff(cal.apply(s, ["cat_table"])[:, 0]) > 0)  # one-attribute rankings are unchanged


def test_platt_fit_skips_attributes_without_both_labels_and_ignores_unknown() -> None:
    S_val = np.array([[0.9, 0.2], [0.8, 0.3], [0.1, 0.4], [0.2, 0.1]])
    Y_val = np.array([[1, 0], [1, -1], [0, 0], [-1, 0]], dtype=np.int8)
    cal = PlattCalibration.fit(S_val, Y_val, ["cat_table", "mat_wood"], probes_hash="h")
    assert set(cal.params) == {"cat_table"}
    assert cal.skipped == {"mat_wood": "0 positive and 3 negative validation objects"}
    with pytest.raises(ValueError, match="needs positives and negatives"):
        fit_platt(np.array([0.1, 0.2]), np.array([False, False]))


def test_calibration_json_round_trip_and_bad_file() -> None:
    cal = PlattCalibration(params={"cat_table": (2.0, -1.0)}, probes_hash="abc", n_val_objects=7)
    back = PlattCalibration.from_json(json.loads(cal.dumps()))
    assert back == cal
    with pytest.raises(ValueError, match=r"params\['cat_table'\] must be two finite numbers"):
        PlattCalibration.from_json({**cal.to_json(), "params": {"cat_table": [1.0, "x"]}}, where="f.json")
    with pytest.raises(ValueError, match="not a frame-calibration/1 file"):
        PlattCalibration.from_json({"format": "other"})


def test_every_rule_is_registered_for_every_input_kind() -> None:
    names = list_methods()
    for rule in RULE_METHODS:
        assert rule in RULES
        for kind in ("vis", "vt", "t"):
            assert method_name(rule, kind) in names
    assert {"frame-vis", "frame-vt", "frame-t"} <= set(names)  # the paper's rule stays registered


def test_rule_methods_reuse_the_siblings_probes(tmp_path: Path) -> None:
    from tests.test_methods_conformance import build_toy

    toy = build_toy(tmp_path / "memory")
    probes_dir = tmp_path / "probes"
    train = toy.training_data(seed=0, probes_dir=probes_dir)
    base = get_method("frame-vis").fit(train)
    cal = get_method("frame-calgeo-vis").fit(train)
    geo = get_method("frame-geo-vis").fit(train)
    assert base.probes_.hash == cal.probes_.hash == geo.probes_.hash
    assert len(list(probes_dir.glob("vis-*"))) == 1  # trained once
    cal_files = list((probes_dir / "calibration").glob("vis-*.json"))
    assert len(cal_files) == 1
    assert json.loads(cal_files[0].read_text())["probes_hash"] == base.probes_.hash
    scene = next(iter(toy.scenes.values()))
    r_base = base.rank(scene, "a wooden table", "wood_table")
    r_geo = geo.rank(scene, "a table", "table")
    assert sorted(r_geo.object_ids) == sorted(scene.object_ids)
    # one attribute: geo is a monotone map of the mean (above the floor) and calibration is monotone, so the top of
    # the ranking is the paper rule's
    top = base.rank(scene, "a table", "table").object_ids[:5]
    assert r_geo.object_ids[:5] == top
    assert cal.rank(scene, "a table", "table").object_ids[:5] == top
    assert r_base.object_ids[0] in scene.object_ids


def test_bench_defaults_report_every_rule_beside_the_papers() -> None:
    from frame_retrieval.bench.harness import default_methods

    have = {"text_encoder", "visual_text_encoder", "decomposer", "probes_dir"}
    world = default_methods(have)
    text = default_methods(have - {"visual_text_encoder"}, text_only=True)
    for rule in RULE_METHODS:
        assert {method_name(rule, "vis"), method_name(rule, "vt")} <= set(world)
        assert method_name(rule, "t") in text and method_name(rule, "t") not in world
    assert {"frame-vis", "frame-vt"} <= set(world) and "frame-t" in text

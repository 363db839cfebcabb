from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.probes import ProbeSet, cache_name, ensure_cache
from frame_retrieval.retrieval import (
    NOTE_NO_PROBE,
    NOTE_NOTHING_RECOGNISED,
    answer_from_scores,
    rank,
    retrieve,
    score_objects,
    usable_terms,
)


@dataclass
class D:
    weights: dict[str, float] = field(default_factory=dict)
    exclusions: dict[str, float] = field(default_factory=dict)


COLS = ["cat_chair", "mat_wood", "mat_metal"]
S = np.array(
    [
        [0.9, 0.2, 0.8],  # o0
        [0.8, 0.9, 0.1],  # o1
        [0.1, 0.9, 0.3],  # o2
    ],
    dtype=np.float32,
)
IDS = ["o0", "o1", "o2"]


def test_score_rule_hand_computed() -> None:
    d = D(weights={"cat_chair": 1.0, "mat_wood": 0.5})
    # o0: (0.9 + 0.1) / 1.5 ; o1: (0.8 + 0.45) / 1.5 ; o2: (0.1 + 0.45) / 1.5
    np.testing.assert_allclose(score_objects(S, COLS, d), [1.0 / 1.5, 1.25 / 1.5, 0.55 / 1.5], rtol=1e-6)
    a = answer_from_scores(S, COLS, IDS, d)
    assert [r.object_id for r in a.ranked] == ["o1", "o0", "o2"]
    assert a.ranked[0].evidence == pytest.approx({"cat_chair": 0.8, "mat_wood": 0.9})
    assert a.note == "" and a.dropped == []


def test_score_rule_with_exclusion_hand_computed() -> None:
    d = D(weights={"cat_chair": 1.0}, exclusions={"mat_metal": 1.0})
    # o0: (0.9 + 0.2) / 2 = 0.55 ; o1: (0.8 + 0.9) / 2 = 0.85 ; o2: (0.1 + 0.7) / 2 = 0.4
    np.testing.assert_allclose(score_objects(S, COLS, d), [0.55, 0.85, 0.4], rtol=1e-6)
    a = answer_from_scores(S, COLS, IDS, d)
    assert [r.object_id for r in a.ranked] == ["o1", "o0", "o2"]
    assert a.exclusions == {"mat_metal": 1.0} and a.ranked[0].evidence["mat_metal"] == pytest.approx(0.1)
    # no exclusion: exactly the paper's rule
    assert np.array_equal(score_objects(S, COLS, D(weights={"cat_chair": 1.0})), S[:, 0].astype(np.float64))


def test_ties_are_broken_by_row_index() -> None:
    tied = np.array([[0.5], [0.7], [0.5], [0.7], [0.5]], dtype=np.float32)
    a = answer_from_scores(tied, ["cat_chair"], [f"o{i}" for i in range(5)], D(weights={"cat_chair": 1.0}))
    assert [r.row for r in a.ranked] == [1, 3, 0, 2, 4]
    assert list(rank(np.array([0.2, 0.2, 0.2]))) == [0, 1, 2]


def _full_sort(scores: np.ndarray) -> np.ndarray:
    """The reference order: score descending, ties by row ascending, NaN last (one full sort)."""
    s = np.asarray(scores, dtype=np.float64)
    return np.lexsort((np.arange(s.shape[0]), -s))


@pytest.mark.parametrize("full_sort_below", [0, None], ids=["selection", "default"])
def test_top_k_by_partial_selection_equals_the_full_sort(
    monkeypatch: pytest.MonkeyPatch, full_sort_below: int | None
) -> None:
    import frame_retrieval.retrieval as retrieval_mod

    if full_sort_below is not None:  # exercise the partial selection on scene-sized vectors too
        monkeypatch.setattr(retrieval_mod, "RANK_FULL_SORT_BELOW", full_sort_below)
    rng = np.random.default_rng(7)
    checked_cut_ties = 0
    for trial in range(300):
        n = int(rng.integers(1, 400))
        levels = int(rng.integers(1, 12))  # few distinct values: many ties, also across the cut
        scores = rng.integers(0, levels, size=n).astype(np.float64) / max(levels - 1, 1)
        if trial % 5 == 0:
            scores = rng.random(n)  # distinct values
        if trial % 7 == 0:
            scores[rng.random(n) < 0.1] = np.nan
        if trial % 11 == 0:
            scores[rng.random(n) < 0.2] = -0.0  # equal to 0.0 for ordering
        full = _full_sort(scores)
        for k in {1, 2, 5, int(rng.integers(1, n + 1)), n, n + 3}:
            got = rank(scores, k)
            assert np.array_equal(got, full[: min(k, n)]), (trial, n, k)
            if k < n and scores[full[k - 1]] == scores[full[k]]:
                checked_cut_ties += 1
    assert checked_cut_ties > 50  # the hard case (equal scores on both sides of the cut) was exercised
    r = rng.random(50)
    assert np.array_equal(rank(r), _full_sort(r)) and np.array_equal(rank(r, None), _full_sort(r))
    with pytest.raises(ValueError, match="positive integer"):
        rank(np.zeros(3), 0)


def test_top_k_on_large_vectors_equals_the_full_sort() -> None:
    """From RANK_SAMPLE_FROM scores on, rank narrows the candidates by a sampled threshold: still the full sort's
    first k, with ties across the cut, NaN, and inputs where the sample's threshold is reached by fewer than k."""
    from frame_retrieval.retrieval import RANK_SAMPLE_FROM

    rng = np.random.default_rng(11)
    n = RANK_SAMPLE_FROM * 2 + 17
    cases = {
        "distinct": rng.random(n),
        "ties": rng.integers(0, 50, size=n) / 49.0,
        "nan": np.where(rng.random(n) < 0.3, np.nan, rng.integers(0, 1000, size=n) / 999.0),
        "one high block": np.concatenate([np.zeros(n - 40), np.ones(40)]),  # the sample misses most of the best
        "almost all nan": np.where(np.arange(n) % 9973 == 5, 0.5, np.nan),  # fewer numbers than k
        "constant": np.full(n, 0.25),
    }
    for name, scores in cases.items():
        full = _full_sort(scores)
        for k in (1, 5, 10, 100, 500):
            assert np.array_equal(rank(scores, k), full[:k]), (name, k)


def test_top_k_answers_equal_the_full_ranking_cut(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    scores = rng.integers(0, 4, size=(500, len(COLS))).astype(np.float32) / 3  # heavy ties in the weighted sum
    ids = [f"o{i}" for i in range(500)]
    d = D(weights={"cat_chair": 1.0, "mat_wood": 0.5}, exclusions={"mat_metal": 0.25})
    full = answer_from_scores(scores, COLS, ids, d)
    for k in (1, 5, 37, 499, 500, 900):
        assert answer_from_scores(scores, COLS, ids, d, top_k=k).ranked == full.ranked[:k]


def test_blocked_top_k_on_a_large_matrix_equals_the_full_ranking() -> None:
    """From BLOCKED_TOP_K_FROM objects on, a top-k answer scores a float32 bound block by block and rescoring only
    the rows near the k-th: the same rows, order and float64 scores as scoring every object, with heavy ties,
    exclusions, several column layouts, a best block the sample misses, and scores outside [0, 1] (no shortcut)."""
    from frame_retrieval.retrieval import BLOCKED_TOP_K_FROM, TOP_K_BLOCK, _blocked_top_k, _terms

    rng = np.random.default_rng(5)
    n = BLOCKED_TOP_K_FROM + TOP_K_BLOCK + 333  # a last block that is partial
    ids = [f"o{i}" for i in range(n)]
    ties = (rng.integers(0, 9, size=(n, len(COLS))) / 8).astype(np.float32)
    smooth = rng.random((n, len(COLS)), dtype=np.float32)
    hidden = np.zeros((n, len(COLS)), dtype=np.float32)
    hidden[n // 3 : n // 3 + 30] = 1.0  # 30 best rows between the sample's strides
    cases = {"ties": ties, "smooth": smooth, "fortran": np.asfortranarray(smooth), "hidden": hidden}
    decs = [
        D(weights={"cat_chair": 1.0}),
        D(weights={"cat_chair": 1.0, "mat_wood": 0.5}, exclusions={"mat_metal": 0.25}),
        D(weights={"mat_wood": 0.3, "mat_metal": 0.3, "cat_chair": 0.4}),
        # relative weights +1 and -1 take the add / subtract passes, the others the multiply-add one
        D(weights={"cat_chair": 1.0, "mat_wood": 1.0}, exclusions={"mat_metal": 1.0}),
        D(weights={"cat_chair": 0.5, "mat_wood": 0.5}, exclusions={"mat_metal": 1.0}),
    ]
    for name, S in cases.items():
        for d in decs:
            full = answer_from_scores(S, COLS, ids, d)
            for k in (1, 5, 40):
                got = answer_from_scores(S, COLS, ids, d, top_k=k)
                assert got.ranked == full.ranked[:k], (name, d, k)
            w, e, _ = usable_terms(COLS, d)
            assert _blocked_top_k(S, *_terms(COLS, w, e), 5) is not None, name  # the shortcut did run
    # scores outside [0, 1] (not probe outputs): no shortcut, the full scoring, the same answer
    wild = smooth * 40 - 20
    w, e, _ = usable_terms(COLS, decs[1])
    assert _blocked_top_k(wild, *_terms(COLS, w, e), 5) is None
    assert answer_from_scores(wild, COLS, ids, decs[1], top_k=5).ranked == answer_from_scores(
        wild, COLS, ids, decs[1]).ranked[:5]


def test_scores_of_a_row_do_not_depend_on_the_other_rows() -> None:
    """score_objects is element-wise: scoring a subset of rows gives bit-identical scores (the blocked top-k's
    rescoring relies on it)."""
    rng = np.random.default_rng(8)
    S = rng.random((5000, len(COLS)), dtype=np.float32)
    d = D(weights={"cat_chair": 0.7, "mat_wood": 0.2}, exclusions={"mat_metal": 0.1})
    full = score_objects(S, COLS, d)
    rows = np.sort(rng.choice(5000, size=37, replace=False))
    assert np.array_equal(score_objects(S[rows], COLS, d), full[rows])
    assert np.array_equal(score_objects(np.asfortranarray(S), COLS, d), full)


def test_empty_weights_rank_nothing() -> None:
    a = answer_from_scores(S, COLS, IDS, D())
    assert a.ranked == [] and a.note == NOTE_NOTHING_RECOGNISED
    with pytest.raises(ValueError, match="nothing to score"):
        score_objects(S, COLS, D())


def test_attributes_without_probe_are_reported_and_dropped() -> None:
    a = answer_from_scores(S, COLS, IDS, D(weights={"cat_chair": 1.0, "mat_leather": 1.0}))
    assert a.dropped == ["mat_leather"] and "mat_leather" in a.note
    assert a.weights == {"cat_chair": 1.0} and [r.object_id for r in a.ranked] == ["o0", "o1", "o2"]
    b = answer_from_scores(S, COLS, IDS, D(weights={"mat_leather": 1.0}))
    assert b.ranked == [] and NOTE_NO_PROBE in b.note


def test_top_k_and_json() -> None:
    a = answer_from_scores(S, COLS, IDS, D(weights={"mat_wood": 1.0}), top_k=2, scene_id="s")
    assert [r.object_id for r in a.ranked] == ["o1", "o2"]
    js = json.loads(json.dumps(a.to_json()))
    assert js["ranked"][0]["evidence"] == {"mat_wood": pytest.approx(0.9)} and js["scene_id"] == "s"
    with pytest.raises(ValueError, match="top_k"):
        answer_from_scores(S, COLS, IDS, D(weights={"mat_wood": 1.0}), top_k=0)


def _probes(attrs: list[str], d: int) -> ProbeSet:
    rng = np.random.default_rng(0)
    k = len(attrs)
    p = {
        "W1": rng.normal(size=(k, d, 8)),
        "b1": np.zeros((k, 8)),
        "W2": rng.normal(size=(k, 8, 4)),
        "b2": np.zeros((k, 4)),
        "W3": rng.normal(size=(k, 4, 1)),
        "b3": np.zeros((k, 1)),
    }
    return ProbeSet(attributes=attrs, input_kind="vis", params=p)


def _scene(n: int = 7, d: int = 5) -> Scene:
    rng = np.random.default_rng(1)
    return Scene(
        scene_id="s1",
        objects=[ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category="Chair") for i in range(n)],
        arrays={"visual": rng.normal(size=(n, d)).astype(np.float32)},
    )


def test_retrieve_eager_equals_lazy() -> None:
    p = _probes(["cat_chair", "mat_wood", "mat_metal", "metallic"], 5)
    d = D(weights={"cat_chair": 1.0, "metallic": 0.5}, exclusions={"mat_wood": 0.7})
    s = _scene()
    eager = retrieve(s, p, d)
    assert cache_name(p) in s.arrays
    lazy = retrieve(_scene(), p, d, lazy=True)
    assert [r.object_id for r in eager.ranked] == [r.object_id for r in lazy.ranked]
    np.testing.assert_allclose([r.score for r in eager.ranked], [r.score for r in lazy.ranked], atol=1e-6)


def test_cli_query_with_oracle_backend(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from frame_retrieval.cli.main import app
    from frame_retrieval.memory.store import MemoryStore

    p = _probes(["cat_chair", "mat_fabric", "super_seating_furniture"], 5)
    p.save(tmp_path / "probes")
    store = MemoryStore.create(tmp_path / "mem", {"source": "test"})
    s = _scene()
    ensure_cache(s, p)
    store.save(s)
    args = ["query", "--memory", str(tmp_path / "mem"), "--probes", str(tmp_path / "probes"), "--scene", "s1"]
    r = CliRunner().invoke(app, [*args, "fabric_chair", "--backend", "oracle", "--top", "3", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert len(out["ranked"]) == 3 and set(out["ranked"][0]["evidence"]) == {"cat_chair", "mat_fabric"}
    scores = [x["score"] for x in out["ranked"]]
    assert scores == sorted(scores, reverse=True)
    r = CliRunner().invoke(app, [*args, "fabric_chair", "--backend", "oracle", "--lazy"])
    assert r.exit_code == 0 and "o" in r.stdout and "cat_chair=" in r.stdout
    r = CliRunner().invoke(app, [*args[:-1], "nope", "fabric_chair", "--backend", "oracle"])
    # an unknown scene is a user error (one `Error:` line naming it, a clean exit), not a crash
    assert isinstance(r.exception, SystemExit) and r.exit_code == 2, (r.exception, r.output)
    assert r.output.startswith("Error: ") and "has no scene 'nope'" in r.output, r.output


def test_carry_note_shows_an_unknown_target_beside_a_non_empty_ranking() -> None:
    from frame_retrieval.queries import get_decomposer
    from frame_retrieval.queries.lexicon import NOTE_TARGET_UNKNOWN
    from frame_retrieval.retrieval import carry_note

    cols = ["cat_chair", "mat_ceramic"]
    s = np.array([[0.1, 0.9], [0.9, 0.2]], dtype=np.float32)
    vase = get_decomposer("lexicon").decompose("a ceramic vase")
    answer = carry_note(answer_from_scores(s, cols, ["o0", "o1"], vase), vase)
    assert [r.object_id for r in answer.ranked] == ["o0", "o1"]  # ranked by ceramic alone
    assert answer.note.startswith(NOTE_TARGET_UNKNOWN) and "vase" in answer.note
    chair = get_decomposer("lexicon").decompose("a wooden chair")
    plain = answer_from_scores(s, cols, ["o0", "o1"], chair)
    assert carry_note(plain, chair).note == plain.note  # nothing to add to a normal answer


def test_carry_note_explains_an_empty_answer() -> None:
    from frame_retrieval.retrieval import carry_note

    d = type("Dec", (), {"weights": {}, "exclusions": {}, "note": "nothing matched the vocabulary"})()
    answer = carry_note(answer_from_scores(S, COLS, IDS, d), d)
    assert answer.ranked == [] and answer.note.startswith(NOTE_NOTHING_RECOGNISED)
    assert "nothing matched the vocabulary" in answer.note

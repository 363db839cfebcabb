"""Behaviour of the baseline methods: zero-shot cosines, RRF, FRAME-ZS prompts and rule, training-unit sampling,
the learned encoders' inference and that they learn an easy toy problem."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests._toy import Toy, build_toy

from frame_retrieval.encoders import HashingTextEncoder, l2_normalize
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.methods._baselines import (
    MAX_NEAR_MISSES,
    MAX_RANDOM_NEGATIVES,
    QueryEmbeddings,
    Unit,
    collect_units,
    mlp_forward,
    sample_epoch,
)
from frame_retrieval.methods.base import TrainingData
from frame_retrieval.methods.biencoder import BiEncoder
from frame_retrieval.methods.crossencoder import CrossEncoder
from frame_retrieval.methods.frame_zs import ATTRIBUTE_PROMPTS, FrameZeroShot, attribute_prompt
from frame_retrieval.methods.registry import get_method
from frame_retrieval.methods.zs_vc import RRF_K, ranks_of, rrf
from frame_retrieval.vocab import ATTRIBUTES


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Toy:
    return build_toy(tmp_path_factory.mktemp("toy-baselines") / "memory")


def _scene(visual: np.ndarray, text: np.ndarray | None = None, meta: dict[str, Any] | None = None) -> Scene:
    n = visual.shape[0]
    arrays = {"visual": visual.astype(np.float32)}
    if text is not None:
        arrays["text"] = text.astype(np.float32)
    objs = [ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category="chair") for i in range(n)]
    return Scene(scene_id="s", objects=objs, arrays=arrays, meta=dict(meta or {}))


class TableEncoder:
    """A text encoder with a fixed vector per known text (l2-normalised), for hand-computed examples."""

    def __init__(self, table: dict[str, Sequence[float]], name: str) -> None:
        self.table = {k: np.asarray(v, dtype=np.float32) for k, v in table.items()}
        self.dim = len(next(iter(table.values())))
        self.name = name

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        rows = [self.table.get(t, np.eye(self.dim, dtype=np.float32)[0]) for t in texts]
        return l2_normalize(np.stack(rows)) if rows else np.zeros((0, self.dim), dtype=np.float32)


@dataclass(frozen=True)
class FixedDecomposition:
    weights: dict[str, float]
    exclusions: dict[str, float] = field(default_factory=dict)


class FixedDecomposer:
    name = "fixed"

    def __init__(self, table: dict[str, FixedDecomposition]) -> None:
        self.table = table

    def decompose(self, text: str) -> FixedDecomposition:
        return self.table.get(text, FixedDecomposition({}))


# ---- zero-shot ---------------------------------------------------------------------------------------------------


def test_zs_visual_is_the_cosine_with_normalised_visual_rows() -> None:
    enc = TableEncoder({"q": [1.0, 0.0]}, "table-enc-zsv")
    scene = _scene(np.array([[0.0, 2.0], [3.0, 0.0], [1.0, 1.0]]))
    m = get_method("zs-visual").fit(TrainingData(resources={"visual_text_encoder": enc}))
    res = m.rank(scene, "q", "chair")
    assert res.object_ids == ["o1", "o2", "o0"]
    np.testing.assert_allclose(res.scores, [1.0, 1 / np.sqrt(2), 0.0], atol=1e-6)


def test_zs_caption_refuses_captions_from_another_encoder() -> None:
    enc = HashingTextEncoder(8)
    m = get_method("zs-caption").fit(TrainingData(resources={"text_encoder": enc}))
    good = _scene(np.zeros((2, 3)), enc.encode(["a chair", "a table"]), {"text_encoder": enc.name})
    assert m.rank(good, "a table", "table").object_ids[0] == "o1"
    bad = replace(good, meta={"text_encoder": "minilm:all-MiniLM-L6-v2@0000"})
    with pytest.raises(ValueError, match="share one embedding space"):
        m.rank(bad, "a table", "table")
    wide = _scene(np.zeros((2, 3)), np.ones((2, 5)))
    with pytest.raises(ValueError, match="5 columns"):
        m.rank(wide, "a table", "table")


def test_rrf_on_a_hand_computed_example() -> None:
    a = np.array([0.9, 0.1, 0.5])  # ranks 1, 3, 2
    b = np.array([0.2, 0.8, 0.6])  # ranks 3, 1, 2
    np.testing.assert_array_equal(ranks_of(a), [1, 3, 2])
    np.testing.assert_array_equal(ranks_of(np.array([1.0, 1.0, 0.0])), [1, 2, 3])  # ties in scene order
    k = RRF_K
    expected = [1 / (k + 1) + 1 / (k + 3), 1 / (k + 3) + 1 / (k + 1), 2 / (k + 2)]
    np.testing.assert_allclose(rrf([a, b]), expected)
    assert RRF_K == 60
    np.testing.assert_allclose(rrf([a, b], k=1), [1 / 2 + 1 / 4, 1 / 4 + 1 / 2, 2 / 3])
    with pytest.raises(ValueError, match="k must be > 0"):
        rrf([a], k=0)


def test_zs_vc_fuses_the_two_zero_shot_rankings() -> None:
    venc = TableEncoder({"q": [1.0, 0.0]}, "table-enc-vc-vis")
    tenc = TableEncoder({"q": [0.0, 1.0]}, "table-enc-vc-txt")
    visual = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])  # visual ranks: o0, o2, o1
    text = l2_normalize(np.array([[0.1, 1.0], [1.0, 1.0], [1.0, 0.0]]))  # caption ranks: o0, o1, o2
    scene = _scene(visual, text)
    m = get_method("zs-vc").fit(TrainingData(resources={"visual_text_encoder": venc, "text_encoder": tenc}))
    res = m.rank(scene, "q", "chair")
    k = RRF_K
    fused = {"o0": 1 / (k + 1) + 1 / (k + 1), "o1": 1 / (k + 3) + 1 / (k + 2), "o2": 1 / (k + 2) + 1 / (k + 3)}
    assert res.object_ids == ["o0", "o1", "o2"]  # o1 and o2 tie: scene order
    np.testing.assert_allclose(res.scores, [fused[o] for o in res.object_ids])


# ---- FRAME-ZS ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("attribute", "prompt"),
    [
        ("cat_chair", "a photo of a chair"),
        ("cat_chest_of_drawers", "a photo of a chest of drawers"),
        ("cat_shelves", "a photo of shelves"),
        ("super_storage_furniture", "storage furniture"),
        ("super_bathroom_fixtures", "bathroom fixture"),
        ("mat_wood", "a photo of an object made of wood"),
        ("mat_ceramic", "a photo of an object made of ceramic"),
        ("size_small", "a photo of a small object"),
        ("size_wide", "a photo of a wide object"),
        ("roughness_glossy", "a photo of a glossy object"),
        ("metallic", "a photo of a metallic object"),
        ("articulatable", "a photo of an articulatable object"),
    ],
)
def test_frame_zs_templates_per_family(attribute: str, prompt: str) -> None:
    assert attribute_prompt(attribute) == prompt


def test_frame_zs_has_one_distinct_prompt_per_attribute() -> None:
    assert list(ATTRIBUTE_PROMPTS) == list(ATTRIBUTES)
    assert len(set(ATTRIBUTE_PROMPTS.values())) == len(ATTRIBUTES)
    assert not any(re.search(r"\broom\b", p) for p in ATTRIBUTE_PROMPTS.values())  # no room prompt
    with pytest.raises(ValueError, match="not a vocabulary attribute"):
        attribute_prompt("mat_plastic")


def test_frame_zs_score_rule_on_a_hand_computed_example() -> None:
    table = {p: [0.0, 0.0, 1.0] for p in ATTRIBUTE_PROMPTS.values()}
    table[ATTRIBUTE_PROMPTS["cat_chair"]] = [1.0, 0.0, 0.0]
    table[ATTRIBUTE_PROMPTS["mat_wood"]] = [0.0, 1.0, 0.0]
    enc = TableEncoder(table, "table-enc-fzs")
    dec = FixedDecomposer(
        {
            "wooden chair": FixedDecomposition({"cat_chair": 1.0, "mat_wood": 0.5}),
            "chair not wood": FixedDecomposition({"cat_chair": 1.0}, {"mat_wood": 1.0}),
        }
    )
    visual = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.8, 0.6, 0.0], [0.0, 0.0, 2.0]])
    scene = _scene(visual)
    m = FrameZeroShot().fit(TrainingData(resources={"visual_text_encoder": enc, "decomposer": dec}))
    # s_chair = [1, 0, .8, 0], s_wood = [0, 1, .6, 0]; score = (1 * s_chair + .5 * s_wood) / 1.5
    res = m.rank(scene, "wooden chair", "wood_chair")
    expect = {"o0": 1 / 1.5, "o1": 0.5 / 1.5, "o2": (0.8 + 0.3) / 1.5, "o3": 0.0}
    assert res.object_ids == ["o2", "o0", "o1", "o3"]
    np.testing.assert_allclose(res.scores, [expect[o] for o in res.object_ids], atol=1e-6)
    # negation (our extension): excluded attribute counts as 1 - s
    res = m.rank(scene, "chair not wood", "chair")
    expect = {"o0": (1 + 1) / 2, "o1": (0 + 0) / 2, "o2": (0.8 + 0.4) / 2, "o3": (0 + 1) / 2}
    np.testing.assert_allclose(res.scores, [expect[o] for o in res.object_ids], atol=1e-6)
    # nothing recognised: all-zero scores, scene order
    res = m.rank(scene, "something", "chair")
    assert res.object_ids == ["o0", "o1", "o2", "o3"]
    np.testing.assert_array_equal(res.scores, np.zeros(4))


# ---- training units and sampling ---------------------------------------------------------------------------------


def _unit(n_pos: int, n_near: int, n_other: int) -> Unit:
    pos = np.arange(n_pos)
    near = np.arange(n_pos, n_pos + n_near)
    others = np.arange(n_pos, n_pos + n_other)  # every non-positive object, near-misses included
    return Unit("s", "c", np.array([10, 11, 12]), pos, near, others)


def test_sampling_takes_all_positives_and_at_most_four_of_each_negative_kind() -> None:
    unit = _unit(n_pos=3, n_near=7, n_other=20)
    near_set, pos_set = set(unit.near_misses.tolist()), set(unit.positives.tolist())
    rng = np.random.default_rng(0)
    seen_near: set[int] = set()
    for _ in range(30):
        q, o, y = sample_epoch([unit], rng)
        assert len(set(q.tolist())) == 1 and int(q[0]) in {10, 11, 12}  # one query form per unit
        assert len(o) == len(set(o.tolist())), "no object twice in one unit"
        assert set(o[y == 1].tolist()) == pos_set
        neg = o[y == 0].tolist()
        sampled_near = neg[:MAX_NEAR_MISSES]
        assert len(sampled_near) == 4 and set(sampled_near) <= near_set
        rand = neg[MAX_NEAR_MISSES:]
        assert len(rand) == MAX_RANDOM_NEGATIVES == 4
        assert not set(rand) & pos_set and not set(rand) & set(sampled_near)
        seen_near |= set(sampled_near)
    assert seen_near == near_set, "near-misses are resampled each epoch"
    # few candidates: every near-miss and every remaining other object is used
    small = _unit(n_pos=1, n_near=2, n_other=4)
    q, o, y = sample_epoch([small], np.random.default_rng(1))
    assert o.tolist() == [0, 1, 2, 3, 4] and y.tolist() == [1, 0, 0, 0, 0]


def test_sampling_is_seeded_and_varies_across_epochs() -> None:
    units = [_unit(2, 6, 15), _unit(1, 0, 9)]
    a = sample_epoch(units, np.random.default_rng(5))
    b = sample_epoch(units, np.random.default_rng(5))
    for x, z in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, z)
    rng = np.random.default_rng(5)
    e1, e2 = sample_epoch(units, rng), sample_epoch(units, rng)
    assert not np.array_equal(e1[1], e2[1])


def test_collect_units_follows_the_protocol_training_pairs(toy: Toy) -> None:
    train = toy.training_data()
    data = collect_units(train, "visual", QueryEmbeddings(HashingTextEncoder(64)), "test")
    pairs = toy.protocol.pairs("train")
    assert len(data.units) == len(pairs)
    pool = toy.protocol.train_pool
    assert data.X.shape == (sum(len(v) for v in pool.values()), 32)
    np.testing.assert_allclose(np.linalg.norm(data.X, axis=1), 1.0, atol=1e-5)
    unseen = set(toy.protocol.unseen_compositions)
    for p, u in zip(pairs, data.units, strict=True):
        assert u.composition == p.composition and u.composition not in unseen
        assert len(u.positives) == len(p.targets) and len(u.near_misses) == len(p.near_misses)
        assert not set(u.others.tolist()) & set(u.positives.tolist())
        assert set(u.near_misses.tolist()) <= set(u.others.tolist())
        assert len(u.positives) + len(u.others) == len(pool[p.scene_id])
        assert len(u.queries) == len(p.query_ids)
        # each positive row is the pool object's normalised visual embedding
        scene = toy.scenes[p.scene_id]
        i = scene.index_of(p.targets[0])
        v = scene.arrays["visual"][i]
        np.testing.assert_allclose(data.X[u.positives[0]], v / np.linalg.norm(v), atol=1e-6)


# ---- learned encoders --------------------------------------------------------------------------------------------


def test_epochs_default_and_override(toy: Toy) -> None:
    """Precedence: the method's own epochs > the run's setting > the paper's default (methods/settings.py)."""
    m = BiEncoder()
    assert m.train_config(toy.training_data(epochs=None)).epochs == 60
    assert m.train_config(toy.training_data(epochs=3)).epochs == 3
    own = BiEncoder(epochs=5)
    assert own.train_config(toy.training_data(epochs=3)).epochs == 5 and own.epochs == 5
    assert own.train_config(toy.training_data(epochs=None)).epochs == 5
    with pytest.raises(ValueError, match="epochs must be an integer"):
        replace(toy.training_data(), config={"epochs": 0})  # the run setting is checked once, on construction
    with pytest.raises(ValueError, match="its epochs argument"):
        BiEncoder(epochs=0).train_config(toy.training_data())


def test_frame_probe_epochs_follow_the_same_precedence(toy: Toy, tmp_path: Path) -> None:
    """FRAME's probes: its own epochs, else the run's, else ProbeConfig's 80; 0 is refused, not ignored."""
    from frame_retrieval.methods.frame import FrameRetriever

    assert FrameRetriever(epochs=1).fit(toy.training_data(epochs=2, probes_dir=tmp_path)).probes_.config.epochs == 1
    assert FrameRetriever().fit(toy.training_data(epochs=2, probes_dir=tmp_path)).probes_.config.epochs == 2
    with pytest.raises(ValueError, match="epochs must be an integer"):
        FrameRetriever(epochs=0).fit(toy.training_data(epochs=2))


def test_variants_read_the_caption_array() -> None:
    assert get_method("biencoder").needs == frozenset({"visual", "text_encoder"})
    assert get_method("biencoder-t").needs == frozenset({"text", "text_encoder"})
    assert get_method("crossencoder-t").needs == frozenset({"text", "text_encoder"})
    with pytest.raises(ValueError, match="object_array must be one of"):
        BiEncoder(object_array="probes")


def _p_at_1(method: Any, toy: Toy, split: str = "val") -> tuple[float, float]:
    """(P@1 of ``method``, expected P@1 of a random ranking) over the split's query-scene pairs."""
    hits, chance = [], []
    for form, pair in toy.protocol.query_scene_pairs(split):
        scene = toy.scenes[pair.scene_id]
        res = method.rank(scene, form.text, pair.composition)
        hits.append(res.object_ids[0] in set(pair.targets))
        chance.append(len(pair.targets) / scene.n_objects)
    return float(np.mean(hits)), float(np.mean(chance))


@pytest.mark.parametrize("name", ["biencoder", "crossencoder"])
def test_learned_methods_learn_an_easy_problem(name: str, toy: Toy) -> None:
    # the toy has ~400 samples per epoch: a small batch gives enough optimiser steps (the paper's is 1024)
    method = get_method(name, batch_size=64).fit(toy.training_data(seed=0, epochs=40))
    p1, chance = _p_at_1(method, toy)
    assert p1 > max(3 * chance, 0.5), f"{name}: P@1 {p1:.2f} vs chance {chance:.2f}"
    assert method.losses_[-1] < method.losses_[0]


def test_crossencoder_split_first_layer_matches_the_full_mlp(toy: Toy) -> None:
    m = CrossEncoder().fit(toy.training_data(seed=1, epochs=2))
    scene = next(iter(toy.scenes.values()))
    text = toy.protocol.query(toy.protocol.pairs("val")[0].query_ids[0]).text
    q = HashingTextEncoder(64).encode([text])[0]
    x = l2_normalize(scene.arrays["visual"])
    full = [(np.vstack([m.query_w1_, m.object_w1_]), m.b1_), *m.head_layers_]
    direct = mlp_forward(np.hstack([np.repeat(q[None], scene.n_objects, 0), x]), full)[:, 0]
    h_q, _ = m.query_half(text)
    np.testing.assert_allclose(m.scores(scene, h_q), direct, rtol=1e-5, atol=1e-5)


def test_biencoder_caches_object_vectors_and_notices_edits(toy: Toy) -> None:
    m = BiEncoder().fit(toy.training_data(seed=2, epochs=2))
    scene = next(iter(toy.scenes.values()))
    text = "a metal chair"
    first = m.rank(scene, text, "metal_chair")
    v1 = m.object_vectors(scene)
    assert m.object_vectors(scene) is v1  # cached
    x = l2_normalize(scene.arrays["visual"])
    np.testing.assert_allclose(v1, l2_normalize(mlp_forward(x, m.object_layers_)), atol=1e-6)
    same = replace(scene, arrays={**scene.arrays, "visual": scene.arrays["visual"].copy()})
    assert m.object_vectors(same) is v1  # same content, new array object: still the cached vectors
    edited = replace(scene, arrays={**scene.arrays, "visual": scene.arrays["visual"][::-1].copy()})
    assert m.object_vectors(edited) is not v1
    second = m.rank(edited, text, "metal_chair")
    np.testing.assert_allclose(sorted(first.scores), sorted(second.scores), atol=1e-6)
    assert first.object_ids != second.object_ids


def test_learned_fit_needs_protocol_and_store() -> None:
    with pytest.raises(ValueError, match="needs the resource 'text_encoder'"):
        BiEncoder().fit(TrainingData())
    with pytest.raises(ValueError, match="needs protocol="):
        CrossEncoder().fit(TrainingData(resources={"text_encoder": HashingTextEncoder(8)}))

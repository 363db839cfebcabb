"""Method registry (grouping, did-you-mean) and the Retriever protocol helpers in methods.base."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.methods import registry
from frame_retrieval.methods.base import (
    NotFittedError,
    RankResult,
    Retriever,
    TrainingData,
    check_is_fitted,
    unmet_needs,
)


class _Fake:
    """A minimal conforming method: scores objects by position, or by a fixed permutation."""

    needs = frozenset({"visual"})

    def __init__(self, name: str = "fake", reverse: bool = False) -> None:
        self.name = name
        self.reverse = reverse

    def fit(self, train: TrainingData) -> _Fake:
        self.seed_ = train.seed
        return self

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        check_is_fitted(self)
        s = np.arange(scene.n_objects, dtype=float)
        return RankResult.from_scores(scene.object_ids, s if self.reverse else -s)


#: The registry facts of :class:`_Fake`.
FAKE = {"needs": _Fake.needs, "input_kind": "visual"}
NAMES = ("tst-frame-vis", "tst-frame-vt", "tst-zs-visual", "tst-crossencoder")


@pytest.fixture
def fakes() -> Iterator[None]:
    registry.register("tst-frame-vis", _Fake, registry.ATTRIBUTE_COMPOSITIONAL, "FRAME-Vis", "fake probes", **FAKE)
    registry.register("tst-zs-visual", _Fake, registry.ZERO_SHOT, "ZS-Visual", "fake zero-shot", **FAKE)
    registry.register("tst-frame-vt", _Fake, registry.ATTRIBUTE_COMPOSITIONAL, "FRAME-VT", "fake probes vt", **FAKE)
    registry.register("tst-crossencoder", _Fake, registry.LEARNED_EMBEDDING, "CrossEncoder", "fake learned", **FAKE)
    yield
    for n in NAMES:
        registry.unregister(n)


def _scene(n: int = 4) -> Scene:
    objs = [ObjectNode(object_id=f"o{i}", asset_id=f"a{i}", category="chair") for i in range(n)]
    return Scene(scene_id="s", objects=objs, arrays={"visual": np.zeros((n, 3), dtype=np.float32)})


def test_unknown_name_suggests_the_closest(fakes: None) -> None:
    with pytest.raises(KeyError) as exc:
        registry.get_method("tst-frame-vsi")
    msg = str(exc.value)
    assert msg.startswith("Unknown method 'tst-frame-vsi'. Did you mean 'tst-frame-vis'? Available: ")
    for n in NAMES:
        assert n in msg


def test_paper_example_message_when_frame_vis_is_registered() -> None:
    if "frame-vis" not in registry.list_methods():
        registry.register("frame-vis", _Fake, registry.ATTRIBUTE_COMPOSITIONAL, "FRAME-Vis", "stand-in", **FAKE)
        added = True
    else:
        added = False
    try:
        with pytest.raises(KeyError) as exc:
            registry.get_method("frame-vsi")
        assert str(exc.value).startswith("Unknown method 'frame-vsi'. Did you mean 'frame-vis'? Available: ")
    finally:
        if added:
            registry.unregister("frame-vis")


def test_no_suggestion_for_a_far_name(fakes: None) -> None:
    with pytest.raises(KeyError) as exc:
        registry.get_spec("qqqqqqqqqqqqq")
    assert "Did you mean" not in str(exc.value)
    assert "Available: " in str(exc.value)


def test_listing_follows_the_papers_groups(fakes: None) -> None:
    names = [n for n in registry.list_methods() if n in NAMES]
    assert names == ["tst-zs-visual", "tst-crossencoder", "tst-frame-vis", "tst-frame-vt"]
    assert [n for n in registry.list_methods(registry.ATTRIBUTE_COMPOSITIONAL) if n in NAMES] == [
        "tst-frame-vis",
        "tst-frame-vt",
    ]
    assert registry.GROUPS == (
        "Zero-shot embedding retrieval",
        "Learned embedding retrieval",
        "LLM-mediated ranking",
        "Retrieval-then-LLM reranking",
        "Attribute-compositional",
    )
    spec = registry.get_spec("tst-frame-vt")
    assert (spec.group, spec.paper_name) == ("Attribute-compositional", "FRAME-VT")


def test_get_method_passes_kwargs_and_returns_unfitted(fakes: None) -> None:
    m = registry.get_method("tst-frame-vis", name="x", reverse=True)
    assert isinstance(m, _Fake) and m.reverse and m.name == "x"
    assert isinstance(m, Retriever)
    with pytest.raises(NotFittedError, match=r"not fitted yet.*fit\(train\)"):
        m.rank(_scene(), "a chair", "chair")


def test_register_validates(fakes: None) -> None:
    with pytest.raises(ValueError, match="already registered"):
        registry.register("tst-frame-vis", _Fake, registry.ZERO_SHOT, "X", "dup", **FAKE)
    with pytest.raises(ValueError, match="not one of the paper's groups"):
        registry.register("tst-other", _Fake, "Magic", "X", "bad group", **FAKE)
    with pytest.raises(ValueError, match="not allowed"):
        registry.register("Bad Name", _Fake, registry.ZERO_SHOT, "X", "bad name", **FAKE)
    registry.register("tst-frame-vis", _Fake, registry.ZERO_SHOT, "X", "replaced", **FAKE, replace=True)
    assert registry.get_spec("tst-frame-vis").group == registry.ZERO_SHOT


def test_parse_method_list(fakes: None) -> None:
    assert registry.parse_method_list(" tst-frame-vis, tst-zs-visual ,") == ["tst-frame-vis", "tst-zs-visual"]
    with pytest.raises(KeyError, match="Did you mean 'tst-zs-visual'"):
        registry.parse_method_list("tst-frame-vis,tst-zs-visaul")
    with pytest.raises(ValueError, match="No method names"):
        registry.parse_method_list(" , ")


def test_rank_result_sorts_stably_and_validates() -> None:
    r = RankResult.from_scores(["a", "b", "c", "d"], np.array([0.5, 0.9, 0.5, 0.1]), 1.0, 2.0)
    assert r.object_ids == ["b", "a", "c", "d"]  # tie a/c keeps scene order
    np.testing.assert_array_equal(r.scores, [0.9, 0.5, 0.5, 0.1])
    assert (r.decompose_ms, r.score_ms) == (1.0, 2.0)
    with pytest.raises(ValueError, match="finite"):
        RankResult.from_scores(["a", "b"], np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match="shape"):
        RankResult(["a", "b"], np.zeros(3))


def test_fit_returns_self_and_needs() -> None:
    """A registered method (zs-visual, whose fit is cheap): ``fit`` returns the method itself, and the needs its
    spec states are the ones it reads: without the scene's visual array it cannot rank, without the visual text
    encoder it cannot fit, and ``unmet_needs`` names exactly what is missing."""
    from frame_retrieval.encoders import HashingTextEncoder

    spec, m = registry.get_spec("zs-visual"), registry.get_method("zs-visual")
    assert m.needs == spec.needs == {"visual", "visual_text_encoder"} and spec.input_kind == "visual"
    with pytest.raises(ValueError, match="visual_text_encoder"):
        registry.get_method("zs-visual").fit(TrainingData())
    assert m.fit(TrainingData(resources={"visual_text_encoder": HashingTextEncoder(3)})) is m
    scene = _scene(3)
    scene.arrays["visual"] = np.random.default_rng(0).standard_normal((3, 3)).astype(np.float32)
    assert sorted(m.rank(scene, "a chair", "chair").object_ids) == ["o0", "o1", "o2"]
    text_only = Scene(scene_id="t", objects=scene.objects, arrays={"text": np.zeros((3, 3), dtype=np.float32)})
    assert unmet_needs(m, text_only, {"visual_text_encoder"}) == {"visual"}
    assert unmet_needs(m, scene) == {"visual_text_encoder"} and unmet_needs(m, scene, {"visual_text_encoder"}) == set()
    with pytest.raises(ValueError, match="visual"):
        m.rank(text_only, "a chair", "chair")


def test_fake_method_manners() -> None:
    m = _Fake()
    assert m.fit(TrainingData(seed=3)) is m and m.seed_ == 3
    assert m.rank(_scene(3), "a chair", "chair").object_ids == ["o0", "o1", "o2"]


def test_spec_validates_its_facts() -> None:
    with pytest.raises(ValueError, match="unknown needs"):
        registry.register("tst-bad", _Fake, registry.ZERO_SHOT, "X", "x", needs=frozenset({"gpu"}), input_kind="visual")
    with pytest.raises(ValueError, match="does not match its needs"):
        registry.register("tst-bad", _Fake, registry.ZERO_SHOT, "X", "x", needs=frozenset({"visual"}),
                          input_kind="caption")
    with pytest.raises(ValueError, match="input_kind must be one of"):
        registry.register("tst-bad", _Fake, registry.ZERO_SHOT, "X", "x", needs=frozenset(), input_kind="audio")
    assert "tst-bad" not in registry.list_methods()


def test_order_is_the_papers_then_ours_by_name_not_import_order() -> None:
    """Within a group: the paper's table 3 order, then our methods by name, whatever was registered first."""
    frame = registry.list_methods(registry.ATTRIBUTE_COMPOSITIONAL)
    assert frame[:3] == ["frame-zs", "frame-vis", "frame-vt"]
    assert frame[3:] == sorted(frame[3:])
    registry.register("frame-aaa-tst", _Fake, registry.ATTRIBUTE_COMPOSITIONAL, "A", "registered last", **FAKE)
    try:
        listed = registry.list_methods(registry.ATTRIBUTE_COMPOSITIONAL)
        assert listed[:3] == ["frame-zs", "frame-vis", "frame-vt"] and listed.index("frame-aaa-tst") == 3
    finally:
        registry.unregister("frame-aaa-tst")


def test_check_is_fitted_with_named_attributes() -> None:
    m = _Fake()
    with pytest.raises(NotFittedError):
        check_is_fitted(m, "seed_")
    m.fit(TrainingData())
    check_is_fitted(m, ["seed_"])

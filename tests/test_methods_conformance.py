"""One conformance test for every registered method (scikit-learn's ``parametrize_with_checks`` manners).

Each method is fitted on a tiny hand-made memory (8 scenes, random-but-structured embeddings, a protocol over a
few compositions) with ``epochs`` overridden to 2, and must: return itself from ``fit``; rank every object of a
scene exactly once with finite, non-increasing ``[n]`` scores; give identical rankings for two fits with the same
seed; raise ``NotFittedError`` before ``fit``; and declare needs that ``base.unmet_needs`` can check.

The toy benchmark is built by tests/_toy.py (shared with tests/test_baselines.py).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests._toy import Toy, build_toy

from frame_retrieval.llm import LLMConfigError
from frame_retrieval.memory.model import Scene
from frame_retrieval.methods.base import ARRAY_NEEDS, RESOURCE_NEEDS, NotFittedError, RankResult, unmet_needs
from frame_retrieval.methods.registry import INPUT_KINDS, get_method, get_spec, list_methods
from frame_retrieval.methods.settings import Resources

# ---- fixtures ----------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Toy:
    return build_toy(tmp_path_factory.mktemp("toy-memory") / "memory")


class Fits:
    """Methods fitted on the toy data, once per (name, run) and test module; each run has its own probes folder."""

    def __init__(self, toy: Toy, root: Path) -> None:
        self.toy, self.root = toy, root
        self.done: dict[tuple[str, int], Any] = {}

    def get(self, name: str, run: int = 0) -> tuple[Any, Any]:
        """(the method, what its fit returned)."""
        key = (name, run)
        if key not in self.done:
            d = self.root / f"{name}-{run}"
            d.mkdir(parents=True, exist_ok=True)
            method = get_method(name)
            self.done[key] = (method, method.fit(self.toy.training_data(seed=0, probes_dir=d)))
        return self.done[key]


@pytest.fixture(scope="module")
def fits(toy: Toy, tmp_path_factory: pytest.TempPathFactory) -> Fits:
    return Fits(toy, tmp_path_factory.mktemp("conformance"))


def _sample_queries(toy: Toy) -> list[tuple[Scene, str, str]]:
    """A few (scene, query text, composition) of the val and test splits, plus one with nothing recognisable."""
    out: list[tuple[Scene, str, str]] = []
    for split in ("val", "test"):
        for p in toy.protocol.pairs(split)[:3]:
            q = toy.protocol.query(p.query_ids[0])
            out.append((toy.scenes[p.scene_id], q.text, p.composition))
    first = next(iter(toy.scenes.values()))
    out.append((first, "zzz qqq", "chair"))
    return out


ALL_METHODS = list_methods()


def test_registry_has_the_baselines() -> None:
    for name in (
        "zs-visual",
        "zs-caption",
        "zs-vc",
        "biencoder",
        "biencoder-t",
        "crossencoder",
        "crossencoder-t",
        "frame-zs",
    ):
        assert name in ALL_METHODS


@pytest.mark.parametrize("name", ALL_METHODS)
def test_declared_name_and_needs(name: str) -> None:
    method = get_method(name)
    assert method.name == name == get_spec(name).name
    assert isinstance(method.needs, frozenset)
    unknown = set(method.needs) - ARRAY_NEEDS - RESOURCE_NEEDS
    assert not unknown, f"{name} declares unknown needs {unknown}"
    assert set(method.needs) & ARRAY_NEEDS, f"{name} reads no scene array"


@pytest.mark.parametrize("name", ALL_METHODS)
def test_rank_before_fit_raises(name: str, toy: Toy) -> None:
    scene = next(iter(toy.scenes.values()))
    with pytest.raises(NotFittedError, match="not fitted"):
        get_method(name).rank(scene, "a wooden table", "wood_table")


@pytest.mark.parametrize("name", ALL_METHODS)
def test_fit_returns_self_and_ranks_every_object(name: str, toy: Toy, fits: Fits) -> None:
    method, fitted = fits.get(name)
    assert fitted is method
    for scene, text, comp in _sample_queries(toy):
        res = method.rank(scene, text, comp)
        assert isinstance(res, RankResult)
        assert sorted(res.object_ids) == sorted(scene.object_ids)
        assert len(set(res.object_ids)) == scene.n_objects
        assert res.scores.shape == (scene.n_objects,)
        assert np.all(np.isfinite(res.scores))
        assert np.all(np.diff(res.scores) <= 0), "scores must be non-increasing (best first)"
        assert math.isfinite(res.decompose_ms) and res.decompose_ms >= 0
        assert math.isfinite(res.score_ms) and res.score_ms >= 0


@pytest.mark.parametrize("name", ALL_METHODS)
def test_same_seed_same_ranking(name: str, toy: Toy, fits: Fits) -> None:
    a, _ = fits.get(name, run=0)
    b, _ = fits.get(name, run=1)
    for scene, text, comp in _sample_queries(toy):
        ra, rb = a.rank(scene, text, comp), b.rank(scene, text, comp)
        assert ra.object_ids == rb.object_ids
        np.testing.assert_array_equal(ra.scores, rb.scores)


@pytest.mark.parametrize("name", ALL_METHODS)
def test_spec_states_the_methods_needs_and_input_kind(name: str) -> None:
    """The registry's facts (read by the harness and the report without building a method) match the method."""
    spec, method = get_spec(name), get_method(name)
    assert spec.needs == method.needs
    assert spec.input_kind in INPUT_KINDS
    assert (spec.input_kind == "visual") == ("visual" in method.needs)


#: Errors a fit or a ranking may raise for a missing need (each names it): a ValueError, the array's KeyError, or
#: the LLM methods' LLMConfigError (no endpoint).
MISSING_NEED_ERRORS = (ValueError, KeyError, LLMConfigError)


@pytest.mark.parametrize("name", ALL_METHODS)
def test_unmet_needs_are_detected(name: str, toy: Toy, fits: Fits, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every declared need is real: without it the method fails (fit without the resource, rank without the
    scene array), and ``unmet_needs`` reports exactly the ones taken away. ``probes`` is left out: FRAME trains
    its probes in ``fit`` (the harness always provides them)."""
    for var in ("FRAME_LLM_BASE_URL", "OPENAI_BASE_URL"):  # no environment fallback for the "llm" resource
        monkeypatch.delenv(var, raising=False)
    method, _ = fits.get(name)
    scene = next(iter(toy.scenes.values()))
    everything = set(RESOURCE_NEEDS)
    assert unmet_needs(method, scene, everything) == set()
    for need in sorted(set(method.needs) & ARRAY_NEEDS):
        # without the array and without any score cache computed from it (FRAME ranks from a valid cache alone)
        bare = replace(scene, scene_id=f"{scene.scene_id}-no-{need}",
                       arrays={k: v for k, v in scene.arrays.items() if k in ARRAY_NEEDS and k != need})
        assert unmet_needs(method, bare, everything) == {need}
        with pytest.raises(MISSING_NEED_ERRORS, match=need):
            method.rank(bare, "a wooden table", "wood_table")
    train = toy.training_data(seed=0)
    for need in sorted(set(method.needs) & RESOURCE_NEEDS - {"probes"}):
        assert unmet_needs(method, scene, everything - {need}) == {need}
        lacking = replace(train, resources=replace(train.resources, **{need: None}))
        assert need not in lacking.resources
        with pytest.raises(MISSING_NEED_ERRORS, match=need):
            get_method(name).fit(lacking)


def test_resources_read_like_a_mapping_of_what_they_hold() -> None:
    res = Resources(decomposer="d")
    assert set(res) == {"decomposer"} and res["decomposer"] == "d" and res.get("llm") is None and len(res) == 1
    with pytest.raises(ValueError, match="Unknown Resources key"):
        Resources.from_mapping({"encoder": 1})

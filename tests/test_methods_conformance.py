"""One conformance test for every registered method (scikit-learn's ``parametrize_with_checks`` manners).

Each method is fitted on a tiny hand-made memory (8 scenes, random-but-structured embeddings, a protocol over a
few compositions) with ``epochs`` overridden to 2, and must: return itself from ``fit``; rank every object of a
scene exactly once with finite, non-increasing ``[n]`` scores; give identical rankings for two fits with the same
seed; raise ``NotFittedError`` before ``fit``; and declare needs that ``base.unmet_needs`` can check.

The builders here (:func:`build_toy`) are reused by tests/test_baselines.py.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from frame_retrieval.encoders import HashingTextEncoder, l2_normalize
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.methods.base import (
    ARRAY_NEEDS,
    RESOURCE_NEEDS,
    NotFittedError,
    RankResult,
    TrainingData,
    unmet_needs,
)
from frame_retrieval.methods.registry import get_method, get_spec, list_methods
from frame_retrieval.protocol import Protocol, build_protocol_from_scenes
from frame_retrieval.vocab import ATTRIBUTES, COMPOSITION_BY_NAME, FINE_TO_SUPER

TOY_CATEGORIES = ("cat_chair", "cat_table", "cat_cabinet", "cat_couch")
TOY_MATERIALS = ("mat_wood", "mat_metal", "mat_fabric")
TOY_SIZES = ("size_small", "size_large")
TOY_WORDS = {
    "cat_chair": "chair",
    "cat_table": "table",
    "cat_cabinet": "cabinet",
    "cat_couch": "couch",
    "mat_wood": "wooden",
    "mat_metal": "metal",
    "mat_fabric": "fabric",
    "size_small": "small",
    "size_large": "large",
}
#: seen compositions (train/val) and unseen ones (test) whose attributes the toy assets have.
TOY_COMPOSITIONS = (
    "cabinet",
    "couch",
    "metal_chair",
    "wood_table",
    "metal_table",
    "large_cabinet",
    "large_table",
    "chair",
    "table",
    "fabric_chair",
)
VIS_DIM = 32
TEXT_DIM = 64


class LinearTower:
    """A toy ``visual_text_encoder``: hashing bag-of-words, then a fixed random linear map into the visual space."""

    def __init__(self, seed: int = 0, dim: int = VIS_DIM) -> None:
        self.base = HashingTextEncoder(TEXT_DIM)
        self.dim = dim
        self.name = f"toy-linear-tower:{seed}:{dim}"
        self.W = np.random.default_rng([seed, 77]).standard_normal((TEXT_DIM, dim)).astype(np.float32)

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        return l2_normalize(self.base.encode(texts) @ self.W)


class ToyLLM:
    """A deterministic in-process stand-in for the ``"llm"`` resource (the LLM baselines' chat client).

    Answers an index-list prompt with the numbered items that share a word with the quoted query (possibly none,
    which exercises the methods' fallback), and a JSON decomposition prompt (HOV-SG) with the query's last word as
    the category. tests/test_llm_methods.py checks the methods against a real HTTP endpoint.
    """

    name = "toy-llm"

    def chat_text(self, messages: list[dict[str, str]], max_tokens: int | None = None, temperature: float = 0.0) -> str:
        prompt = messages[-1]["content"]
        m = re.search(r'"([^"]*)"', prompt)
        words = m.group(1).lower().split() if m else []
        if "JSON" in prompt:
            return json.dumps({"room": "any", "category": words[-1] if words else "object", "attributes": []})
        items = re.findall(r"^(\d+)\. (.*)$", prompt, flags=re.MULTILINE)
        return ", ".join(k for k, text in items if set(words) & set(text.lower().split()))


def toy_decomposer() -> Any:
    from frame_retrieval.queries import get_decomposer

    return get_decomposer("lexicon")


@dataclass
class Toy:
    """A built toy benchmark: scenes, their store and protocol, and a TrainingData factory."""

    scenes: dict[str, Scene]
    store: MemoryStore
    protocol: Protocol
    prototypes: dict[str, np.ndarray]

    def training_data(self, seed: int = 0, epochs: int | None = 2, probes_dir: Path | None = None) -> TrainingData:
        config: dict[str, Any] = {"progress": False, "threads": 1}
        if epochs is not None:
            config["epochs"] = epochs
        resources: dict[str, Any] = {
            "text_encoder": HashingTextEncoder(TEXT_DIM),
            "visual_text_encoder": LinearTower(0),
            "decomposer": toy_decomposer(),
            "llm": ToyLLM(),
        }
        if probes_dir is not None:
            resources["probes_dir"] = probes_dir
        pool = self.protocol.train_pool
        return TrainingData(
            protocol=self.protocol,
            store=self.store,
            train_pool=[(s, o) for s, ids in pool.items() for o in ids],
            seen_compositions=tuple(self.protocol.seen_compositions),
            query_forms={
                c: tuple(f.text for f in self.protocol.queries_for(c)) for c in self.protocol.seen_compositions
            },
            seed=seed,
            config=config,
            resources=resources,
        )


def build_toy(root: Path, seed: int = 0, n_scenes: int = 8, n_objects: int = 40, n_assets: int = 200) -> Toy:
    """A tiny labelled memory where every asset is one category x material x size, with learnable embeddings.

    ``visual`` = normalised sum of per-attribute prototype vectors + noise (``[n, 32]``); ``text`` = the hashing
    encoding of a caption naming the attributes (``[n, 64]``). Every vocabulary attribute is labelled (False unless
    the asset has it), so targets and near-misses are well defined.
    """
    rng = np.random.default_rng([seed, 1])
    protos = {a: rng.standard_normal(VIS_DIM).astype(np.float32) for a in ATTRIBUTES}
    hashing = HashingTextEncoder(TEXT_DIM)
    assets = []
    for i in range(n_assets):
        cat = TOY_CATEGORIES[int(rng.integers(len(TOY_CATEGORIES)))]
        mat = TOY_MATERIALS[int(rng.integers(len(TOY_MATERIALS)))]
        size = TOY_SIZES[int(rng.integers(len(TOY_SIZES)))]
        positives = {cat, FINE_TO_SUPER[cat], mat, size}
        vis = sum(protos[a] for a in positives) / 2.0 + 0.3 * rng.standard_normal(VIS_DIM)
        caption = f"a {TOY_WORDS[size]} {TOY_WORDS[mat]} {TOY_WORDS[cat]}"
        assets.append((f"asset_{i:03d}", cat, positives, vis.astype(np.float32), caption))
    scenes: dict[str, Scene] = {}
    for s in range(n_scenes):
        picks = rng.choice(n_assets, size=n_objects, replace=False)
        objs: list[ObjectNode] = []
        vis_rows, captions = [], []
        for k, j in enumerate(picks):
            aid, cat, positives, vis, caption = assets[int(j)]
            objs.append(
                ObjectNode(
                    object_id=f"s{s}_o{k:02d}",
                    asset_id=aid,
                    category=cat.removeprefix("cat_"),
                    labels={a: a in positives for a in ATTRIBUTES},
                    room="r0",
                    caption=caption,
                    short_caption=cat.removeprefix("cat_"),
                )
            )
            vis_rows.append(vis + 0.05 * rng.standard_normal(VIS_DIM).astype(np.float32))
            captions.append(caption)
        sid = f"scene_{s:02d}"
        scenes[sid] = Scene(
            scene_id=sid,
            objects=objs,
            arrays={
                "visual": np.stack(vis_rows).astype(np.float32),
                "text": hashing.encode(captions),
            },
            rooms=[Room("r0", "living_room")],
            meta={"text_encoder": hashing.name, "toy": True},
        )
    store = MemoryStore.create(root, {"toy": True})
    store.save_many(list(scenes.values()))
    comps = [COMPOSITION_BY_NAME[c] for c in TOY_COMPOSITIONS]
    protocol = build_protocol_from_scenes(list(scenes.values()), seed=seed, compositions=comps)
    return Toy(scenes=scenes, store=store, protocol=protocol, prototypes=protos)


# ---- fixtures ----------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Toy:
    return build_toy(tmp_path_factory.mktemp("toy-memory") / "memory")


_FITTED: dict[tuple[str, int], Any] = {}


def _fit(name: str, toy: Toy, tmp: Path, run: int = 0) -> Any:
    """Fit ``name`` on the toy data once per (name, run); each run gets its own probes folder."""
    key = (name, run)
    if key not in _FITTED:
        d = tmp / f"{name}-{run}"
        d.mkdir(parents=True, exist_ok=True)
        method = get_method(name)
        _FITTED[key] = (method, method.fit(toy.training_data(seed=0, probes_dir=d)))
    return _FITTED[key]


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
def test_fit_returns_self_and_ranks_every_object(name: str, toy: Toy, tmp_path_factory: pytest.TempPathFactory) -> None:
    method, fitted = _fit(name, toy, tmp_path_factory.getbasetemp() / "conformance")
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
def test_same_seed_same_ranking(name: str, toy: Toy, tmp_path_factory: pytest.TempPathFactory) -> None:
    base = tmp_path_factory.getbasetemp() / "conformance"
    a, _ = _fit(name, toy, base, run=0)
    b, _ = _fit(name, toy, base, run=1)
    for scene, text, comp in _sample_queries(toy):
        ra, rb = a.rank(scene, text, comp), b.rank(scene, text, comp)
        assert ra.object_ids == rb.object_ids
        np.testing.assert_array_equal(ra.scores, rb.scores)


@pytest.mark.parametrize("name", ALL_METHODS)
def test_unmet_needs_are_detected(name: str, toy: Toy) -> None:
    method = get_method(name)
    scene = next(iter(toy.scenes.values()))
    everything = set(RESOURCE_NEEDS)
    assert unmet_needs(method, scene, everything) == set()
    arrays = set(method.needs) & ARRAY_NEEDS
    bare = replace(scene, arrays={k: v for k, v in scene.arrays.items() if k not in arrays})
    assert unmet_needs(method, bare, everything) == arrays
    resources = set(method.needs) & RESOURCE_NEEDS
    assert unmet_needs(method, scene, everything - resources) == resources

"""The toy benchmark the method tests fit on: a tiny labelled memory with learnable embeddings and a protocol.

Shared by tests/test_methods_conformance.py and tests/test_baselines.py (test modules do not import each other).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.encoders import HashingTextEncoder, l2_normalize
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.methods.base import TrainingData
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

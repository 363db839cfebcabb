"""Cross-scene search (``frame search``, ``frame_retrieval.search``): over every scene of a memory folder, an SQLite
file and a PostgreSQL memory, equal to the per-scene answers merged (score descending, ties by scene order then
row). Real SQLite files and a real PostgreSQL server (skipped, or failed with FRAME_REQUIRE_POSTGRES=1, as in
``tests/test_memory_db.py``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests._db import database_copy, random_probes
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.memory import MemoryStore
from frame_retrieval.memory.db import open_reader
from frame_retrieval.probes import ProbeSet
from frame_retrieval.probes.pipeline import cache_memory
from frame_retrieval.protocol import Protocol
from frame_retrieval.queries.base import Decomposition
from frame_retrieval.queries.factory import get_decomposer
from frame_retrieval.retrieval import query_memory, retrieve
from frame_retrieval.search import search_memory, search_scores

runner = CliRunner()
#: Queries checked against the per-scene answers: the first form of every composition, every STEP-th of them.
STEP = 3


@pytest.fixture(scope="module")
def probes_dir(small_world_folder: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return random_probes(small_world_folder, tmp_path_factory.mktemp("search-probes") / "probes")


@pytest.fixture(scope="module", params=["folder", "sqlite", "postgresql"])
def memory(request: pytest.FixtureRequest, small_world_folder: Path, probes_dir: Path,
           tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The small world as a folder, or in a database with the score caches of half the scenes stored (the other
    half are scored in RAM by the search)."""
    if request.param == "folder":
        yield str(small_world_folder)
        return
    for loc in database_copy(request.param, small_world_folder, tmp_path_factory.mktemp("search-db")):
        ids = MemoryStore(small_world_folder).scene_ids()
        cache_memory(loc, probes_dir, scene_ids=ids[::2])
        yield loc


def _merged(memory: str, probes: ProbeSet, texts: list[str], k: int, scene_ids: list[str]) -> list[list[Any]]:
    """The per-scene top-k answers (``retrieve`` on each loaded scene, as `frame query` answers) merged into one
    list per query: score descending, ties by the scene's place in ``scene_ids`` then row; the first k."""
    decomposer = get_decomposer("lexicon")
    decs = [decomposer.decompose(t) for t in texts]
    found: list[list[tuple[float, int, int, dict[str, Any]]]] = [[] for _ in texts]
    with open_reader(memory) as store:
        for pos, sid in enumerate(scene_ids):
            scene = store.load(sid)
            for q, dec in enumerate(decs):
                for r in retrieve(scene, probes, dec, top_k=k).ranked:
                    found[q].append((-r.score, pos, r.row, {"scene_id": sid, "object_id": r.object_id, "row": r.row,
                                                             "score": r.score, "evidence": r.evidence}))
    return [[hit for *_, hit in sorted(f, key=lambda t: t[:3])[:k]] for f in found]


def test_search_equals_the_per_scene_answers_merged(memory: str, small_world_folder: Path, small_protocol: Path,
                                                    probes_dir: Path) -> None:
    protocol = Protocol.load(small_protocol)
    texts = [forms[0].text for forms in protocol.queries.values()][::STEP]
    all_ids = MemoryStore(small_world_folder).scene_ids()
    probes = ProbeSet.load(probes_dir)
    subset = [all_ids[5], all_ids[1], all_ids[12]]  # an order of its own: ties follow it
    for scene_ids, k in ((all_ids, 5), (subset, 7)):
        want = _merged(memory, probes, texts, k, scene_ids)
        for text, expected in zip(texts, want, strict=True):
            answer, _ = search_memory(memory, probes_dir, text, top_k=k,
                                      scene_ids=None if scene_ids is all_ids else scene_ids)
            assert [h.to_json() for h in answer.hits] == expected, text
            assert answer.n_scenes == len(scene_ids)
    answer, _ = search_memory(memory, probes_dir, texts[0], top_k=3)
    assert answer.n_objects == sum(MemoryStore(small_world_folder).n_objects(s) for s in all_ids)
    if memory == str(small_world_folder):  # a folder's scenes hold no cache for these probes: all scored in RAM
        assert answer.computed == all_ids
    else:  # half of them were cached by `frame probes cache` (read as rows); the others are scored in RAM
        assert answer.computed == all_ids[1::2]


def test_the_same_hits_from_every_engine(small_world_folder: Path, probes_dir: Path, memory: str) -> None:
    a, _ = search_memory(memory, probes_dir, "a wooden chair, not metal", top_k=10)
    b, _ = search_memory(str(small_world_folder), probes_dir, "a wooden chair, not metal", top_k=10)
    assert a.hits and [h.to_json() for h in a.hits] == [h.to_json() for h in b.hits]
    # the best hit is the best of its scene in `frame query`
    best = a.hits[0]
    one, _, _ = query_memory(memory, probes_dir, best.scene_id, "a wooden chair, not metal", top_k=1)
    assert one.ranked[0].object_id == best.object_id and one.ranked[0].score == best.score


def test_cli_search(memory: str, probes_dir: Path, small_world_folder: Path) -> None:
    args = ["search", "a ceramic vase", "--memory", memory, "--probes", str(probes_dir), "--top", "4"]
    r = runner.invoke(app, [*args, "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert len(doc["hits"]) == 4 and doc["n_scenes"] == len(MemoryStore(small_world_folder).scene_ids())
    assert doc["query"] == "a ceramic vase" and doc["decomposition"]["weights"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "  1. " in r.output and doc["hits"][0]["object_id"] in r.output
    ids = MemoryStore(small_world_folder).scene_ids()
    r = runner.invoke(app, [*args, "--json", "--scenes", f"{ids[3]},{ids[0]}"])
    assert r.exit_code == 0 and {h["scene_id"] for h in json.loads(r.output)["hits"]} <= {ids[0], ids[3]}
    r = runner.invoke(app, [*args, "--scenes", "house_0x0"])
    assert r.exit_code == 2 and "has no scene 'house_0x0'" in r.output and "Did you mean" in r.output, r.output
    r = runner.invoke(app, [*args, "--scenes", " , "])
    assert r.exit_code == 2 and "No scene to search" in r.output
    r = runner.invoke(app, [*args[:-1], "0"])
    assert r.exit_code == 2 and "--top must be a positive integer" in r.output


def test_search_scores_breaks_ties_by_scene_then_row() -> None:
    cols = ["cat_chair", "mat_wood"]
    S1 = np.array([[0.5, 0.5], [0.75, 0.25], [0.5, 0.5]], np.float32)
    S2 = np.array([[0.5, 0.5], [0.2, 0.2]], np.float32)
    parts = [("b", ["b0", "b1", "b2"], S1), ("a", ["a0", "a1"], S2)]

    d = Decomposition(weights={"cat_chair": 1.0, "mat_wood": 1.0, "mat_metal": 1.0})
    ans = search_scores(parts, cols, d, top_k=4)
    assert [(h.scene_id, h.object_id) for h in ans.hits] == [("b", "b0"), ("b", "b1"), ("b", "b2"), ("a", "a0")]
    assert ans.dropped == ["mat_metal"] and "no probe for mat_metal" in ans.note and ans.n_objects == 5
    assert ans.hits[0].evidence == {"cat_chair": 0.5, "mat_wood": 0.5}
    assert [h.object_id for h in search_scores(parts, cols, d, top_k=None).hits] == ["b0", "b1", "b2", "a0", "a1"]
    empty = search_scores(parts, cols, Decomposition(weights={}), top_k=3)
    assert empty.hits == [] and "no recognised attribute" in empty.note

"""Tests of the protocol package: split, training pool, pairs, near-misses, query forms, files, stats, CLI."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.protocol import (
    Protocol,
    ProtocolError,
    build_protocol_from_scenes,
    check_query_form,
    classify_objects,
    generate_all_query_forms,
    protocol_stats,
    split_sizes,
)
from frame_retrieval.protocol import build as build_mod
from frame_retrieval.protocol.model import PROTOCOL_FILES
from frame_retrieval.vocab import (
    ATTRIBUTES,
    COMPOSITION_BY_NAME,
    COMPOSITIONS,
    FAMILIES,
    FINE_TO_SUPER,
    Composition,
)

# ---- hand-built scenes -------------------------------------------------------------------------------------------


def _asset_labels(rng: random.Random, fine: str | None) -> dict[str, bool]:
    """Full (known) labels for an asset of fine category ``fine`` (None = a bathroom fixture with no fine category)."""
    labels = {a: False for a in ATTRIBUTES}
    if fine is None:
        labels["super_bathroom_fixtures"] = True
    else:
        labels[fine] = True
        labels[FINE_TO_SUPER[fine]] = True
    labels[rng.choice(["size_small", "size_medium", "size_large"])] = True
    labels["size_tall"] = rng.random() < 0.35
    labels["size_low"] = not labels["size_tall"] and rng.random() < 0.3
    labels["size_wide"] = rng.random() < 0.4
    for m in FAMILIES["material"]:
        labels[m] = rng.random() < 0.35
    labels[rng.choice(["roughness_matte", "roughness_glossy"])] = True
    labels["metallic"] = rng.random() < 0.4
    labels["articulatable"] = rng.random() < 0.3
    return labels


def make_scenes(n_scenes: int = 24, objects_per_scene: int = 40, seed: int = 0) -> list[Scene]:
    """A tiny fully labelled world: a catalogue of assets reused across scenes with heavy-tailed popularity."""
    rng = random.Random(seed)
    fines: list[str | None] = [*FINE_TO_SUPER, None]
    catalogue = [(f"asset{i:03d}", fine, _asset_labels(rng, fine)) for i, fine in enumerate(fines * 12)]
    weights = [1.0 / (1 + i % 37) for i in range(len(catalogue))]
    scenes = []
    for s in range(n_scenes):
        rooms = [Room(f"r{j}", t) for j, t in enumerate(["living_room", "bedroom", "kitchen", "bathroom"][: 2 + s % 3])]
        objs = []
        for k, (aid, fine, labels) in enumerate(rng.choices(catalogue, weights=weights, k=objects_per_scene)):
            objs.append(
                ObjectNode(
                    object_id=f"s{s:02d}_o{k:03d}",
                    asset_id=aid,
                    category=fine or "toilet",
                    labels=dict(labels),
                    room=rooms[k % len(rooms)].room_id,
                )
            )
        scenes.append(Scene(scene_id=f"scene{s:02d}", objects=objs, rooms=rooms, meta={"synthetic": True}))
    return scenes


@pytest.fixture(scope="module")
def scenes() -> list[Scene]:
    return make_scenes()


@pytest.fixture(scope="module")
def protocol(scenes: list[Scene]) -> Protocol:
    return build_protocol_from_scenes(scenes, seed=3)


@pytest.fixture(scope="module")
def saved(protocol: Protocol, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return protocol.save(tmp_path_factory.mktemp("proto"))


# ---- split ------------------------------------------------------------------------------------------------------


def test_split_sizes() -> None:
    assert split_sizes(168) == (117, 25, 26)
    assert split_sizes(24) == (16, 4, 4)  # 24*25/168 = 3.57 -> 4, 24*26/168 = 3.71 -> 4
    assert split_sizes(10) == (7, 1, 2)  # 1.49 -> 1, 1.55 -> 2
    assert split_sizes(3) == (1, 1, 1)
    with pytest.raises(ProtocolError, match="at least 3 scenes"):
        split_sizes(2)


def test_split_partitions_scenes(protocol: Protocol, scenes: list[Scene]) -> None:
    sp = protocol.splits
    assert [len(sp[k]) for k in ("train", "val", "test")] == [16, 4, 4]
    all_ids = sp["train"] + sp["val"] + sp["test"]
    assert sorted(all_ids) == sorted(s.scene_id for s in scenes)
    assert len(set(all_ids)) == len(all_ids)


def test_training_pool_is_asset_disjoint(protocol: Protocol, scenes: list[Scene]) -> None:
    by_id = {s.scene_id: s for s in scenes}
    eval_assets = {o.asset_id for sp in ("val", "test") for s in protocol.splits[sp] for o in by_id[s].objects}
    pool = protocol.train_pool
    assert set(pool) == set(protocol.splits["train"])
    n_pool = 0
    for sid, oids in pool.items():
        objs = {o.object_id: o for o in by_id[sid].objects}
        assert all(objs[o].asset_id not in eval_assets for o in oids)
        # and nothing that could be kept was dropped
        assert {o for o, ob in objs.items() if ob.asset_id not in eval_assets} == set(oids)
        n_pool += len(oids)
    c = protocol.meta["counts"]
    assert c["train_pool_objects"] == n_pool
    assert c["train_pool_removed_objects"] == c["objects"]["train"] - n_pool > 0  # the rule removes a real share


def test_unseen_attributes_in_train_pool_and_val(protocol: Protocol, scenes: list[Scene]) -> None:
    by_id = {s.scene_id: s for s in scenes}
    pool_objs = [o for sid, oids in protocol.train_pool.items() for o in by_id[sid].objects if o.object_id in set(oids)]
    val_objs = [o for sid in protocol.splits["val"] for o in by_id[sid].objects]
    train_objs = [o for sid in protocol.splits["train"] for o in by_id[sid].objects]
    unseen_attrs = {a for comp in COMPOSITIONS if comp.unseen for a in comp.attributes}
    for a in unseen_attrs:
        assert any(o.has(a) for o in train_objs), a
        assert any(o.has(a) for o in val_objs), a
    missing = sorted(a for a in unseen_attrs if not any(o.has(a) for o in pool_objs))
    assert sorted(protocol.meta["counts"]["unseen_attributes_missing_from_pool"]) == missing


def test_unseen_compositions_only_in_test(protocol: Protocol) -> None:
    unseen = set(protocol.unseen_compositions)
    assert len(unseen) == 17 and len(protocol.seen_compositions) == 43
    assert not unseen & {p.composition for p in protocol.pairs("train")}
    assert not unseen & {p.composition for p in protocol.pairs("val")}
    assert {p.composition for p in protocol.pairs("test")} <= unseen
    assert protocol.pairs("test") and protocol.pairs("val") and protocol.pairs("train")


def test_constraint_retries_or_fails_clearly(scenes: list[Scene]) -> None:
    # glossy only in one scene: no split can put it in both train and validation
    lone = [
        Scene(s.scene_id, [ObjectNode(o.object_id, o.asset_id, o.category, dict(o.labels)) for o in s.objects])
        for s in scenes
    ]
    for i, s in enumerate(lone):
        for o in s.objects:
            o.labels["roughness_glossy"] = i == 0 and o.labels["roughness_glossy"]
    with pytest.raises(ProtocolError, match=r"roughness_glossy \(1 scene"):
        build_protocol_from_scenes(lone, seed=0)
    # glossy in exactly two scenes: a valid split exists and is found by retrying seeded shuffles
    for i, s in enumerate(lone):
        for o in s.objects:
            o.labels["roughness_glossy"] = i in (0, 1) and not o.labels["roughness_matte"]
    p = build_protocol_from_scenes(lone, seed=0)
    assert p.meta["split_attempt"] > 0
    assert {"scene00", "scene01"} <= set(p.splits["train"]) | set(p.splits["val"])


# ---- pairs, targets, near-misses --------------------------------------------------------------------------------


def _obj(oid: str, **labels: bool) -> ObjectNode:
    return ObjectNode(object_id=oid, asset_id=f"a_{oid}", category="x", labels=labels)


def test_near_miss_definition_on_a_hand_made_scene() -> None:
    objs = [
        _obj("t1", cat_chair=True, mat_fabric=True),  # target
        _obj("n1", cat_chair=True, mat_fabric=False),  # near-miss: material negative
        _obj("n2", cat_chair=False, mat_fabric=True),  # near-miss: category negative
        _obj("u1", cat_chair=True),  # fabric unknown -> undetermined, not a near-miss
        _obj("x1", cat_chair=False, mat_fabric=False),  # two misses: neither
        _obj("x2", cat_chair=False),  # category negative, fabric unknown: neither
    ]
    labels = Scene("s", objs).label_matrix()
    t, nm, un = classify_objects(labels, COMPOSITION_BY_NAME["fabric_chair"])
    ids = np.array([o.object_id for o in objs])
    assert list(ids[t]) == ["t1"]
    assert list(ids[nm]) == ["n1", "n2"]
    assert list(ids[un]) == ["u1"]
    # C1: no near-misses by definition
    t, nm, un = classify_objects(labels, COMPOSITION_BY_NAME["chair"])
    assert list(ids[t]) == ["t1", "n1", "u1"] and not nm.any()
    # three attributes: all but one positive, the remaining one negative
    objs3 = [
        _obj("t", super_seating_furniture=True, size_medium=True, mat_fabric=True),
        _obj("n_size", super_seating_furniture=True, size_medium=False, mat_fabric=True),
        _obj("n_cat", super_seating_furniture=False, size_medium=True, mat_fabric=True),
        _obj("two", super_seating_furniture=True, size_medium=False, mat_fabric=False),
    ]
    t, nm, un = classify_objects(
        Scene("s3", objs3).label_matrix(), COMPOSITION_BY_NAME["medium_fabric_seating_furniture"]
    )
    assert t.tolist() == [True, False, False, False]
    assert nm.tolist() == [False, True, True, False]
    assert not un.any()


def test_every_kept_pair_has_a_target_and_the_right_sets(protocol: Protocol, scenes: list[Scene]) -> None:
    by_id = {s.scene_id: s for s in scenes}
    kept = {(p.split, p.scene_id, p.composition) for p in protocol.all_pairs}
    for p in protocol.all_pairs:
        assert p.targets and len(p.query_ids) == 10
        sc = by_id[p.scene_id]
        comp = COMPOSITION_BY_NAME[p.composition]
        allowed = set(protocol.train_pool[p.scene_id]) if p.split == "train" else set(sc.object_ids)
        objs = [o for o in sc.objects if o.object_id in allowed]
        assert set(p.targets) == {o.object_id for o in objs if all(o.has(a) for a in comp.attributes)}
        for oid in p.near_misses:
            o = sc.objects[sc.index_of(oid)]
            assert sum(o.has(a) for a in comp.attributes) == len(comp.attributes) - 1
        assert not set(p.targets) & set(p.near_misses)
    # combinations without a target are dropped, the others kept
    for split in ("val", "test"):
        for sid in protocol.splits[split]:
            for comp in COMPOSITIONS:
                if comp.unseen != (split == "test"):
                    continue
                has_target = any(all(o.has(a) for a in comp.attributes) for o in by_id[sid].objects)
                assert ((split, sid, comp.name) in kept) == has_target
    assert protocol.n_pairs("val") == 10 * len(protocol.pairs("val"))


# ---- query forms ------------------------------------------------------------------------------------------------


def test_all_600_forms_follow_the_rules() -> None:
    forms = generate_all_query_forms()
    assert len(forms) == 60
    n = {"direct": 0, "indirect": 0}
    for name, fs in forms.items():
        comp = COMPOSITION_BY_NAME[name]
        assert [f.query_id for f in fs] == [f"{name}/q{i:02d}" for i in range(10)]
        assert len({f.text for f in fs}) == 10, name
        kinds = [f.kind for f in fs]
        expected = ["direct"] * 10 if comp.cls == "C1" else ["direct"] * 7 + ["indirect"] * 3
        assert kinds == expected, name
        for f in fs:
            assert check_query_form(f.text, comp, f.kind) == [], (name, f.text)
            n[f.kind] += 1
    assert n == {"direct": 444, "indirect": 156}


def test_forms_use_many_surface_forms_and_paper_examples() -> None:
    forms = generate_all_query_forms()
    texts = [f.text for fs in forms.values() for f in fs]
    assert len(set(texts)) == 600
    joined = " ".join(texts).lower()
    for phrase in (
        "crafted from timber",
        "with a reflective sheen",
        "storage furniture",
        "bathroom fixture",
        "ceiling lamp",
    ):
        assert phrase in joined
    wood = " ".join(f.text for f in forms["wood_table"]).lower()
    assert "wooden" in wood and "made of wood" in wood and "timber" in wood
    for name in ("metal_table", "metal_chair", "metal_storage_furniture", "wide_metal_storage_furniture"):
        assert all("metallic" not in f.text.lower() for f in forms[name])  # the metal note


@pytest.mark.parametrize(
    ("text", "composition", "problem"),
    [
        ("Find the red chair.", "chair", "colour word 'red'"),
        ("Find the chair in the kitchen.", "chair", "room/location word 'kitchen'"),
        ("Find the chair here.", "chair", "banned word 'here'"),
        ("Find the chair by the wall.", "chair", "banned word 'wall'"),
        ("Find the seat.", "chair", "head noun 'chair' missing"),
        ("Find the metallic table.", "metal_table", "metal note"),
        ("Find the metal cabinet.", "metallic_cabinet", "metal note"),
        ("Find the wooden chair.", "fabric_chair", "required property 'mat_fabric' not expressed"),
        ("Find the wooden fabric chair.", "fabric_chair", "does not require"),
        ("Find the largest table.", "large_table", "comparative/superlative 'largest'"),
        ("Find the cabinet with drawers.", "cabinet", "construction detail 'drawers'"),
        ("Find the chair upholstered in cloth.", "fabric_chair", "states 'mat_fabric' only indirectly"),
        ("Find the fabric chair", "fabric_chair", "end with"),
    ],
)
def test_checker_flags_rule_breaks(text: str, composition: str, problem: str) -> None:
    problems = check_query_form(text, COMPOSITION_BY_NAME[composition], "direct")
    assert any(problem in p for p in problems), problems


def test_checker_allows_words_inside_the_head_noun() -> None:
    assert check_query_form("Find the wall lamp.", Composition("w", "C1", ("cat_wall_lamp",), False)) == []
    assert (
        check_query_form(
            "Find the ceramic bathroom fixture.", COMPOSITION_BY_NAME["ceramic_bathroom_fixtures"], "direct"
        )
        == []
    )
    assert (
        check_query_form("Find the chest of drawers.", Composition("c", "C1", ("cat_chest_of_drawers",), False)) == []
    )
    assert "indirect request paraphrases no property" in check_query_form(
        "Find the fabric chair.", COMPOSITION_BY_NAME["fabric_chair"], "indirect"
    )


# ---- files, determinism, loading ---------------------------------------------------------------------------------


def test_files_and_round_trip(saved: Path, protocol: Protocol) -> None:
    assert sorted(p.name for p in saved.iterdir()) == sorted(PROTOCOL_FILES)
    loaded = Protocol.load(saved)
    assert loaded.splits == protocol.splits
    assert loaded.train_pool == protocol.train_pool
    assert loaded.pairs("val") == protocol.pairs("val")
    assert [q.text for q in loaded.queries_for("fabric_chair")] == [
        q.text for q in protocol.queries_for("fabric_chair")
    ]
    assert loaded.memory_root is None and loaded.synthetic
    first = json.loads((saved / "pairs.jsonl").read_text().splitlines()[0])
    assert set(first) == {"split", "scene_id", "composition", "class", "targets", "near_misses", "unknown", "query_ids"}
    qs = json.loads((saved / "queries.json").read_text())
    assert (qs["format"], qs["version"]) == ("frame-protocol-queries", 1)
    assert set(qs["queries"]["chair"][0]) == {"query_id", "text", "kind"}
    comps = json.loads((saved / "compositions.json").read_text())["compositions"]
    assert len(comps) == 60 and sum(c["unseen"] for c in comps) == 17
    pairs = list(loaded.query_scene_pairs("test"))
    assert len(pairs) == loaded.n_pairs("test") and pairs[0][0].composition == pairs[0][1].composition


def test_same_seed_same_bytes(scenes: list[Scene], saved: Path, tmp_path: Path) -> None:
    again = build_protocol_from_scenes(make_scenes(), seed=3).save(tmp_path / "again")
    for name in PROTOCOL_FILES:
        assert (again / name).read_bytes() == (saved / name).read_bytes(), name
    other = build_protocol_from_scenes(scenes, seed=4)
    assert other.splits != Protocol.load(saved).splits


def test_load_errors(saved: Path, tmp_path: Path) -> None:
    with pytest.raises(ProtocolError, match="does not exist"):
        Protocol.load(tmp_path / "nope")
    d = tmp_path / "broken"
    d.mkdir()
    for name in PROTOCOL_FILES:
        (d / name).write_bytes((saved / name).read_bytes())
    (d / "queries.json").unlink()
    with pytest.raises(ProtocolError, match=r"lacks queries\.json"):
        Protocol.load(d)
    (d / "queries.json").write_bytes((saved / "queries.json").read_bytes())
    (d / "protocol.json").write_text('{"version": 1, ')
    with pytest.raises(ProtocolError, match=r"protocol\.json: not valid JSON"):
        Protocol.load(d)
    meta = json.loads((saved / "protocol.json").read_text())
    (d / "protocol.json").write_text(json.dumps({**meta, "version": 99}))
    with pytest.raises(ProtocolError, match="version 99"):
        Protocol.load(d)
    (d / "protocol.json").write_text(json.dumps({**meta, "format": "something-else"}))
    with pytest.raises(ProtocolError, match="expected 'frame-protocol'"):
        Protocol.load(d)
    (d / "protocol.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "splits"}))
    with pytest.raises(ProtocolError, match="missing field"):
        Protocol.load(d)
    (d / "protocol.json").write_bytes((saved / "protocol.json").read_bytes())
    lines = (saved / "pairs.jsonl").read_text().splitlines()
    bad = json.loads(lines[0]) | {"composition": "flying_chair"}
    (d / "pairs.jsonl").write_text("\n".join([json.dumps(bad), *lines[1:]]) + "\n")
    with pytest.raises(ProtocolError, match=r"pairs\.jsonl:1: composition 'flying_chair'"):
        Protocol.load(d)
    (d / "pairs.jsonl").write_text(lines[0] + "\n{not json\n")
    with pytest.raises(ProtocolError, match=r"pairs\.jsonl:2: not valid JSON"):
        Protocol.load(d)


# ---- stats ------------------------------------------------------------------------------------------------------


def test_stats_shape_and_values(protocol: Protocol) -> None:
    s = protocol_stats(protocol)
    assert s["label"] == "synthetic world"
    rows = s["rows"]
    assert len(rows) == 7 * 4 + 3 * 3
    assert all(set(r) == {"table", "row", "column", "ours", "paper", "ratio"} for r in rows)
    cell = {(r["table"], r["row"], r["column"]): r for r in rows}
    assert cell[("1", "C1", "val_pairs")]["paper"] == 1190
    assert cell[("1", "Total", "val_pairs")]["ours"] == protocol.n_pairs("val")
    assert cell[("1", "Total", "test_pairs")]["ours"] == protocol.n_pairs("test")
    assert cell[("1", "C1", "near_misses_per_scene")]["ours"] is None
    assert cell[("2", "Scenes", "train")]["ours"] == 16 and cell[("2", "Scenes", "train")]["paper"] == 117
    assert cell[("2", "Objects / scene", "val")]["ours"] == 40.0
    c2 = [p for p in protocol.all_pairs if p.cls == "C2" and p.split != "train"]
    assert cell[("1", "C2", "targets_per_scene")]["ours"] == pytest.approx(
        np.mean([len(p.targets) for p in c2]), abs=1e-4
    )
    r = cell[("1", "C5", "val_pairs")]
    assert r["ratio"] == pytest.approx(r["ours"] / r["paper"], abs=1e-4)
    json.dumps(s)  # serialisable


# ---- CLI --------------------------------------------------------------------------------------------------------


class _FakeStore:
    def __init__(self, scenes: list[Scene]) -> None:
        self._scenes = {s.scene_id: s for s in scenes}
        self.meta: dict[str, Any] = {"synthetic": True, "world": "test"}

    def scene_ids(self) -> list[str]:
        return sorted(self._scenes)

    def iter_scenes(self) -> Any:
        return (self._scenes[i] for i in self.scene_ids())

    def content_hash(self) -> str:
        return "abc123"


def test_cli_build_and_stats(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    world = tmp_path / "world"
    world.mkdir()
    monkeypatch.setattr(build_mod, "_open_store", lambda root: _FakeStore(make_scenes()))
    runner = CliRunner()
    res = runner.invoke(app, ["protocol", "build", "--world", str(world), "--out", str(tmp_path / "p"), "--seed", "3"])
    assert res.exit_code == 0, res.output
    assert "val pairs" in res.output
    p = Protocol.load(tmp_path / "p")
    assert p.memory_root == world.resolve() and p.memory_hash == "abc123"
    res2 = runner.invoke(
        app, ["protocol", "build", "--memory", str(world), "--out", str(tmp_path / "p2"), "--seed", "3"]
    )
    assert res2.exit_code == 0, res2.output
    assert (tmp_path / "p2" / "pairs.jsonl").read_bytes() == (tmp_path / "p" / "pairs.jsonl").read_bytes()

    res = runner.invoke(app, ["protocol", "stats", "--protocol", str(tmp_path / "p"), "--json"])
    assert res.exit_code == 0, res.output
    out = res.output.strip().splitlines()
    assert len(out) == 1
    obj = json.loads(out[0])
    assert {"table": "1", "row": "C1", "column": "val_pairs"}.items() <= obj["rows"][0].items()
    assert obj["synthetic"] is True
    res = runner.invoke(app, ["protocol", "stats", "--protocol", str(tmp_path / "p")])
    assert res.exit_code == 0 and "synthetic world" in res.output and "Objects / scene" in res.output


def test_build_from_a_real_memory_store(tmp_path: Path) -> None:
    store_mod = pytest.importorskip("frame_retrieval.memory.store")
    root = tmp_path / "mem"
    store = store_mod.MemoryStore.create(root, {"synthetic": True, "world": "hand-made", "seed": 0})
    for sc in make_scenes():
        store.save(sc)
    runner = CliRunner()
    res = runner.invoke(app, ["protocol", "build", "--world", str(root), "--out", str(tmp_path / "p"), "--seed", "3"])
    assert res.exit_code == 0, res.output
    p = Protocol.load(tmp_path / "p")
    assert p.memory_hash == store_mod.MemoryStore.open(root).content_hash()
    assert p.memory_root == root.resolve() and p.synthetic
    assert p.meta["memory"]["meta"]["world"] == "hand-made"
    assert p.splits == build_protocol_from_scenes(make_scenes(), seed=3).splits
    res = runner.invoke(app, ["protocol", "build", "--world", str(tmp_path), "--out", str(tmp_path / "q")])
    assert res.exit_code != 0 and "memory" in res.output.lower()


def test_cli_errors(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["protocol", "build", "--out", str(tmp_path / "p")])
    assert res.exit_code != 0 and "--world" in res.output
    res = runner.invoke(app, ["protocol", "build", "--world", str(tmp_path / "none"), "--out", str(tmp_path / "p")])
    assert res.exit_code != 0 and "does not exist" in res.output
    res = runner.invoke(app, ["protocol", "stats", "--protocol", str(tmp_path / "none")])
    assert res.exit_code != 0 and "frame protocol build" in res.output


# ---- on the embedded small world (when the session fixture exists) ----------------------------------------------


def test_on_small_world(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    try:
        world = request.getfixturevalue("small_world")
    except pytest.FixtureLookupError:
        pytest.skip("the small_world fixture (tests/conftest.py) is not available yet")
    from frame_retrieval.protocol import build_protocol

    out = build_protocol(Path(world), tmp_path / "p", seed=0)
    p = Protocol.load(out)
    s = protocol_stats(p)
    assert p.n_pairs("val") > 0 and p.n_pairs("test") > 0
    assert s["synthetic"] is True
    assert all(len(q.targets) >= 1 for q in p.all_pairs)

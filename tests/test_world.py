"""The embedded synthetic world: determinism, labels from attributes, shapes, rooms/edges, OOV, metadata, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from frame_retrieval.attributes import AssetMeta, MaterialPart, label_asset
from frame_retrieval.memory.db import DbStore, export_folder, open_reader
from frame_retrieval.memory.store import MemoryStore
from frame_retrieval.vocab import FINE_CATEGORIES, N_ATTRIBUTES
from frame_retrieval.world import GENERATOR_VERSION, WORLD_NAME, WorldError, build_world, load_visual_text_tower
from frame_retrieval.world.captions import FIELDS
from frame_retrieval.world.catalogue import CATEGORIES, build_catalogue
from frame_retrieval.world.houses import VOCAB_CATEGORIES, AssetPicker, generate_house
from frame_retrieval.world.perception import PerceptionConfig


@pytest.fixture(scope="module")
def store(small_world: Path) -> DbStore | MemoryStore:
    return open_reader(small_world)


@pytest.fixture(scope="module")
def scenes(store: MemoryStore) -> list:
    return list(store.iter_scenes())


@pytest.fixture(scope="module")
def catalogue(small_world: Path) -> dict[str, dict]:
    doc = json.loads((small_world / "assets.json").read_text())
    return {a["asset_id"]: a for a in doc["assets"]}


def test_world_metadata_says_synthetic(small_world: Path, store: MemoryStore, scenes: list) -> None:
    meta = json.loads((small_world / "world.json").read_text())
    assert meta["name"] == WORLD_NAME and meta["synthetic"] is True
    assert meta["seed"] == 0 and meta["size"] == "small" and meta["version"] == GENERATOR_VERSION
    assert "perception" in meta["calibration"] and meta["calibration"]["perception"]["visual_dim"] == 1152
    assert store.meta["synthetic"] is True and store.meta["world"] == WORLD_NAME
    for s in scenes:
        assert s.meta["synthetic"] is True
        assert (s.meta["world"], s.meta["seed"], s.meta["version"]) == (WORLD_NAME, 0, GENERATOR_VERSION)
    assert meta["counts"]["houses"] == len(scenes) == 24
    assert meta["counts"]["objects"] == sum(s.n_objects for s in scenes)


def test_sizes_look_like_homes(scenes: list) -> None:
    per_house = np.mean([s.n_objects for s in scenes])
    rooms = np.mean([len(s.rooms) for s in scenes])
    assert 80 <= per_house <= 140, per_house
    assert 4.5 <= rooms <= 6.0, rooms
    room_types = {r.room_type for s in scenes for r in s.rooms}
    assert {"living_room", "kitchen", "bedroom", "bathroom"} <= room_types


def test_arrays_shapes_and_finite(scenes: list) -> None:
    for s in scenes:
        v, t = s.array("visual"), s.array("text")
        assert v.shape == (s.n_objects, 1152) and t.shape == (s.n_objects, 384)
        assert v.dtype == np.float32 and t.dtype == np.float32
        assert np.isfinite(v).all() and np.isfinite(t).all()
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-4)
        np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-4)


def test_labels_come_from_attributes(scenes: list, catalogue: dict[str, dict]) -> None:
    """An object's labels equal label_asset of its asset's raw catalogue metadata (recomputed here)."""
    checked = 0
    for s in scenes[:4]:
        for o in s.objects:
            a = catalogue[o.asset_id]
            meta = AssetMeta(
                asset_id=a["asset_id"],
                category=a["category"],
                dims=tuple(a["dims"]),
                materials=tuple(MaterialPart(m["name"], m["roughness"], m["metallic"], m["weight"]) for m in a["materials"]),
                articulatable=a["articulatable"],
                super_category=a["super_category"],
            )
            assert o.labels == label_asset(meta), o.asset_id
            assert o.category == a["category"]
            checked += 1
    assert checked > 200
    lm = scenes[0].label_matrix()
    assert lm.shape == (scenes[0].n_objects, N_ATTRIBUTES)


def test_instances_of_one_asset_share_caption_and_labels(scenes: list) -> None:
    seen: dict[str, tuple[str, dict]] = {}
    repeats = 0
    for s in scenes:
        for o in s.objects:
            if o.asset_id in seen:
                repeats += 1
                assert seen[o.asset_id] == (o.caption, o.labels)
            seen[o.asset_id] = (o.caption, o.labels)
    assert repeats > 100  # assets recur across houses


def test_captions_have_six_fields(scenes: list) -> None:
    for o in scenes[0].objects:
        lines = o.caption.split("\n")
        assert [ln.split(":", 1)[0] for ln in lines] == list(FIELDS)
        assert o.short_caption == lines[0].split(": ", 1)[1]
        assert all(len(ln.split(": ", 1)[1]) > 5 for ln in lines)


def test_rooms_and_edges_consistent(scenes: list) -> None:
    relations = set()
    for s in scenes:
        ids = set(s.object_ids)
        room_ids = {r.room_id for r in s.rooms}
        assert len(room_ids) == len(s.rooms)
        assert all(o.room in room_ids for o in s.objects)
        by_id = {o.object_id: o for o in s.objects}
        for e in s.edges:
            assert e.subject in ids and e.object in ids and e.subject != e.object
            assert by_id[e.subject].room == by_id[e.object].room
            relations.add(e.relation)
            if e.relation == "on":
                sub, obj = by_id[e.subject], by_id[e.object]
                bottom = sub.center[2] - sub.size[2] / 2
                top = obj.center[2] + obj.size[2] / 2
                assert abs(bottom - top) < 1e-3
        for o in s.objects:
            assert all(x > 0 for x in o.size)
            assert o.center[2] - o.size[2] / 2 + 1e-3 >= 0.0
    assert relations == {"on", "next to", "under"}


def test_oov_categories_and_bathroom_fixtures(scenes: list) -> None:
    cats = {o.category for s in scenes for o in s.objects}
    oov = cats - VOCAB_CATEGORIES
    assert len(oov) >= 15, sorted(oov)
    assert {"toilet", "sink", "bathtub"} & cats
    fixtures = [o for s in scenes for o in s.objects if o.category in ("toilet", "sink", "bathtub", "shower")]
    assert fixtures and all(o.has("super_bathroom_fixtures") for o in fixtures)
    assert all(not any(o.has(c) for c in FINE_CATEGORIES) for o in fixtures)
    # every vocabulary category occurs
    fine = {c for s in scenes for o in s.objects for c in FINE_CATEGORIES if o.has(c)}
    assert fine == set(FINE_CATEGORIES)


def test_catalogue_raw_metadata(catalogue: dict[str, dict]) -> None:
    assert len(catalogue) > 1000
    a = next(iter(catalogue.values()))
    for key in ("category", "super_category", "dims", "materials", "articulatable", "style", "colour"):
        assert key in a
    names = [m["name"] for a in catalogue.values() for m in a["materials"]]
    assert any("Steel" in n for n in names) and any("Wood" in n or "Oak" in n for n in names)
    assert all(1 <= len(a["materials"]) <= 3 for a in catalogue.values())
    assert all(0.0 <= m["roughness"] <= 1.0 and 0.0 <= m["metallic"] <= 1.0 for a in catalogue.values() for m in a["materials"])
    assert len({a["category"] for a in catalogue.values()}) == len(CATEGORIES)


def test_generator_is_deterministic_in_memory() -> None:
    def house(seed: int) -> list:
        cat = build_catalogue(np.random.default_rng([seed, 1]), "small")
        h = generate_house(np.random.default_rng([seed, 2, 0]), "h", AssetPicker(cat), ("modern",))
        return [(p.object_id, p.asset.asset_id, p.center, p.size) for p in h.objects] + h.edges

    assert house(3) == house(3)
    assert house(3) != house(4)


@pytest.mark.slow
def test_build_twice_same_bytes(small_world: Path, world_cache_dir: Path, tmp_path: Path) -> None:
    again = build_world("small", 0, tmp_path / "again", cache_dir=world_cache_dir)
    for rel in ("world.json", "assets.json", "text_tower.safetensors"):
        assert (small_world / rel).read_bytes() == (again / rel).read_bytes(), rel
    # the memory: the same content (the database file records when its schema was made, so bytes differ), and
    # the exports byte-identical
    with open_reader(small_world) as a, open_reader(again) as b:
        assert a.content_hash(include_caches=True) == b.content_hash(include_caches=True)
        ea, eb = export_folder(a, tmp_path / "export-a"), export_folder(b, tmp_path / "export-b")
    for rel in ("memory.json", "scenes/house_000.json", "scenes/house_000.safetensors", "scenes/house_023.safetensors"):
        assert (ea / rel).read_bytes() == (eb / rel).read_bytes(), rel


def test_world_memory_is_a_database_and_rebuild_replaces_it(small_world: Path, world_cache_dir: Path,
                                                              tmp_path: Path) -> None:
    """`frame world build` writes DIR/memory.db (no folder-format files); building again over a world (also one
    made before the database store, with memory.json + scenes/) leaves one memory.db with the same content."""
    assert (small_world / "memory.db").is_file()
    assert not (small_world / "memory.json").exists() and not (small_world / "scenes").exists()
    assert json.loads((small_world / "world.json").read_text())["files"]["memory"] == "memory.db"
    with open_reader(small_world) as store:
        assert isinstance(store, DbStore) and store.engine == "sqlite"
        want = store.content_hash()
        old = export_folder(store, tmp_path / "w")  # an old-style world folder: memory.json + scenes/
    for name in ("world.json", "assets.json", "text_tower.safetensors"):
        (old / name).write_bytes((small_world / name).read_bytes())
    build_world("small", 0, old, cache_dir=world_cache_dir)
    assert not (old / "memory.json").exists() and not (old / "scenes").exists()
    with open_reader(old) as store:
        assert isinstance(store, DbStore) and store.content_hash() == want


def test_text_tower(small_world: Path, scenes: list) -> None:
    tower = load_visual_text_tower(small_world)
    q = tower.encode(["a bed", "a potted plant"])
    assert q.shape == (2, tower.dim) and tower.dim == 1152
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
    # zero-shot text->visual retrieval is meaningful: beds score higher on "a bed" than other objects on average
    v = np.concatenate([s.array("visual") for s in scenes[:6]])
    is_bed = np.array([o.has("cat_bed") for s in scenes[:6] for o in s.objects])
    sim = v @ q[0]
    assert is_bed.any() and sim[is_bed].mean() > sim[~is_bed].mean()


def test_refuses_non_world_folder(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(WorldError, match="not empty"):
        build_world("small", 0, tmp_path)
    with pytest.raises(WorldError, match="size"):
        build_world("medium", 0, tmp_path / "x")  # type: ignore[arg-type]
    with pytest.raises(WorldError, match="seed"):
        build_world("small", -1, tmp_path / "x")


def test_perception_config_validates() -> None:
    with pytest.raises(ValueError, match="probability"):
        PerceptionConfig(p_material_omit=1.5)
    with pytest.raises(ValueError, match=">= 0"):
        PerceptionConfig(appearance_noise=-0.1)


def test_cli_refuses_and_info(small_world: Path, tmp_path: Path) -> None:
    from frame_retrieval.cli.main import app

    runner = CliRunner()
    (tmp_path / "occupied.txt").write_text("x")
    res = runner.invoke(app, ["world", "build", "--size", "small", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "not empty" in res.output
    res = runner.invoke(app, ["world", "build", "--size", "huge", "--out", str(tmp_path / "w")])
    assert res.exit_code == 2 and "small" in res.output
    res = runner.invoke(app, ["world", "info", "--world", str(small_world)])
    assert res.exit_code == 0 and json.loads(res.output)["synthetic"] is True

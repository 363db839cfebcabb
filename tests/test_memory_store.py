"""The scene memory store: round trip, determinism, every validation error, atomicity, incremental editing."""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from safetensors.numpy import save_file

from frame_retrieval.memory import (
    Edge,
    MemoryFormatError,
    MemoryStore,
    ObjectNode,
    Room,
    Scene,
    load_scene,
    save_scene,
    scene_content_hash,
)


def make_scene(scene_id: str = "house_1", n: int = 4, seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    rooms = [Room("r0", "living_room"), Room("r1", "bedroom")]
    objects = [
        ObjectNode(
            object_id=f"o{i}",
            asset_id=f"asset_{i % 3}",
            category="ArmChair" if i % 2 == 0 else "DiningTable",
            labels={"cat_chair": i % 2 == 0, "mat_wood": True} if i != 1 else {},
            center=(0.1 * i, -1.25, 0.45),
            size=(0.6, 0.7, 0.9 + i / 3),
            room="r0" if i % 2 == 0 else ("r1" if i != 3 else None),
            caption=f"Type: chair number {i}. Material: wood.",
            short_caption="chair" if i % 2 == 0 else "",
            extra={"product": f"Chair Ünï {i}", "parts": ["seat", "legs"], "roughness": 0.5},
        )
        for i in range(n)
    ]
    edges = [Edge("o0", "near", "o1"), Edge("o2", "on", "o0")] if n >= 3 else []
    return Scene(
        scene_id=scene_id,
        objects=objects,
        arrays={
            "visual": rng.standard_normal((n, 8)).astype(np.float32),
            "text": rng.standard_normal((n, 5)).astype(np.float32),
            "cache.abc123": rng.random((n, 3)).astype(np.float32),
        },
        edges=edges,
        rooms=rooms,
        meta={"world": "test", "seed": 7, "synthetic": True, "caches": {"cache.abc123": ["a", "b", "c"]}},
    )


def assert_same_scene(a: Scene, b: Scene) -> None:
    assert a.scene_id == b.scene_id
    assert a.objects == b.objects
    assert a.edges == b.edges
    assert a.rooms == b.rooms
    assert a.meta == b.meta
    assert sorted(a.arrays) == sorted(b.arrays)
    for name in a.arrays:
        assert b.arrays[name].dtype == np.float32
        assert a.arrays[name].tobytes() == b.arrays[name].tobytes(), name


# ------------------------------------------------------------------------------------------------ round trip
def test_round_trip_all_fields_bit_identical(tmp_path: Path) -> None:
    scene = make_scene()
    json_path = save_scene(scene, tmp_path / "house_1")
    assert json_path == tmp_path / "house_1.json"
    assert (tmp_path / "house_1.safetensors").exists()
    back = load_scene(json_path)
    assert_same_scene(scene, back)
    assert back.objects[0].extra["product"] == "Chair Ünï 0"
    assert back.objects[3].room is None
    assert back.objects[1].labels == {}
    # every path form loads the same scene
    for p in (tmp_path / "house_1", tmp_path / "house_1.safetensors"):
        assert_same_scene(scene, load_scene(p))


def test_save_into_folder_uses_scene_id_and_handles_dotted_ids(tmp_path: Path) -> None:
    scene = make_scene("house.v2")
    path = save_scene(scene, tmp_path)
    assert path.name == "house.v2.json"
    assert_same_scene(scene, load_scene(path))


def test_empty_scene_round_trip(tmp_path: Path) -> None:
    scene = Scene("empty", arrays={"visual": np.zeros((0, 4), np.float32)})
    back = load_scene(save_scene(scene, tmp_path / "empty"))
    assert back.n_objects == 0 and back.arrays["visual"].shape == (0, 4)


def test_fortran_ordered_and_float64_arrays(tmp_path: Path) -> None:
    scene = make_scene()
    vis = np.asfortranarray(np.arange(32, dtype=np.float32).reshape(4, 8))
    scene.arrays["visual"] = vis
    scene.arrays["text"] = scene.arrays["text"].astype(np.float64)  # converted to float32
    back = load_scene(save_scene(scene, tmp_path / "s"))
    np.testing.assert_array_equal(back.arrays["visual"], vis)
    assert back.arrays["text"].dtype == np.float32
    np.testing.assert_array_equal(back.arrays["text"], scene.arrays["text"].astype(np.float32))


def test_store_round_trip_and_api(tmp_path: Path) -> None:
    store = MemoryStore.create(tmp_path / "mem", {"world": "test", "seed": 3, "synthetic": True})
    a, b = make_scene("a", seed=1), make_scene("b", n=6, seed=2)
    store.save(a)
    store.save(b)
    again = MemoryStore.open(tmp_path / "mem")
    assert again.scene_ids() == ["a", "b"]
    assert len(again) == 2 and "a" in again and "zzz" not in again
    assert again.meta == {"world": "test", "seed": 3, "synthetic": True}
    assert again.n_objects("b") == 6
    assert_same_scene(b, again.load("b"))
    assert [s.scene_id for s in again.iter_scenes(progress=True)] == ["a", "b"]
    index = json.loads((tmp_path / "mem" / "memory.json").read_text())
    assert index["format"] == "frame-memory" and [s["scene_id"] for s in index["scenes"]] == ["a", "b"]
    # replacing keeps the order; removing drops files and index entry
    store.save(make_scene("a", n=2, seed=9))
    assert MemoryStore(tmp_path / "mem").n_objects("a") == 2
    store.remove("a")
    assert MemoryStore(tmp_path / "mem").scene_ids() == ["b"]
    assert not (tmp_path / "mem" / "scenes" / "a.json").exists()
    assert not (tmp_path / "mem" / "scenes" / "a.safetensors").exists()
    with pytest.raises(KeyError, match="Did you mean 'b'"):
        store.load("bb")
    with pytest.raises(KeyError):
        store.remove("a")


def test_create_refuses_existing_and_open_refuses_missing(tmp_path: Path) -> None:
    MemoryStore.create(tmp_path)
    with pytest.raises(MemoryFormatError, match="already exists"):
        MemoryStore.create(tmp_path)
    with pytest.raises(MemoryFormatError, match="no memory index"):
        MemoryStore(tmp_path / "nope")


def test_save_many_and_set_meta(tmp_path: Path) -> None:
    store = MemoryStore.create(tmp_path)
    store.save_many([make_scene(f"s{i}", seed=i) for i in range(3)], progress=True)
    store.set_meta({"world": "w2"})
    again = MemoryStore(tmp_path)
    assert again.scene_ids() == ["s0", "s1", "s2"] and again.meta == {"world": "w2"}


# ------------------------------------------------------------------------------------------------ determinism
def test_same_scene_saved_twice_gives_identical_bytes(tmp_path: Path) -> None:
    p1 = save_scene(make_scene(), tmp_path / "one")
    scene = make_scene()
    scene.meta = dict(reversed(list(scene.meta.items())))  # insertion order must not matter
    scene.objects[0].labels = dict(reversed(list(scene.objects[0].labels.items())))
    p2 = save_scene(scene, tmp_path / "two")
    assert p1.read_bytes() == p2.read_bytes()
    assert (tmp_path / "one.safetensors").read_bytes() == (tmp_path / "two.safetensors").read_bytes()
    for i in range(5):  # repeated saves (safetensors metadata comes from a hash map: keep it to one key)
        save_scene(make_scene(), tmp_path / f"rep{i}")
        assert (tmp_path / f"rep{i}.safetensors").read_bytes() == (tmp_path / "one.safetensors").read_bytes()
    # load -> save reproduces the same bytes too
    p3 = save_scene(load_scene(p1), tmp_path / "three")
    assert p1.read_bytes() == p3.read_bytes()


def test_store_determinism_and_content_hash(tmp_path: Path) -> None:
    s1, s2 = MemoryStore.create(tmp_path / "m1", {"seed": 1}), MemoryStore.create(tmp_path / "m2", {"seed": 1})
    s1.save_many([make_scene("a"), make_scene("b", seed=4)])
    s2.save_many([make_scene("b", seed=4), make_scene("a")])  # other order: same content
    assert (tmp_path / "m1/scenes/a.json").read_bytes() == (tmp_path / "m2/scenes/a.json").read_bytes()
    h = s1.content_hash()
    assert h == s2.content_hash() and len(h) == 64
    assert MemoryStore(tmp_path / "m1").content_hash() == h  # stable across re-opening
    # the index digest equals the in-memory hash of the scene
    entry = json.loads((tmp_path / "m1/memory.json").read_text())["scenes"][0]
    assert entry["content_sha256"] == scene_content_hash(make_scene("a"))

    # refreshing a probe score cache does not change the content hash (unless asked)
    full = s1.content_hash(include_caches=True)
    sc = s1.load("a")
    sc.arrays["cache.abc123"] = sc.arrays["cache.abc123"] + 1
    sc.meta["caches"] = {"cache.abc123": ["x", "y", "z"]}
    s1.save(sc)
    assert s1.content_hash() == h
    assert s1.content_hash(include_caches=True) != full

    # any real change does
    sc.objects[0].caption = "changed"
    s1.save(sc)
    assert s1.content_hash() != h
    s2.set_meta({"seed": 2})
    assert s2.content_hash() != h


def test_load_refuses_files_changed_behind_the_index_and_reindex_accepts_them(tmp_path: Path) -> None:
    store = MemoryStore.create(tmp_path)
    store.save(make_scene("a"))
    h = store.content_hash()
    save_scene(make_scene("a", n=2), tmp_path / "scenes")  # written outside the store
    with pytest.raises(MemoryFormatError, match=r"differs from the version recorded in memory\.json"):
        MemoryStore(tmp_path).load("a")
    assert store.reindex() == ["a"]
    assert MemoryStore(tmp_path).load("a").n_objects == 2
    assert MemoryStore(tmp_path).content_hash() != h


# ------------------------------------------------------------------------------------------------ validation
def _write_doc(tmp_path: Path, mutate: Any, scene: Scene | None = None) -> Path:
    """Save a valid scene, then rewrite its JSON after ``mutate(doc)`` (keeping the arrays hash valid)."""
    path = save_scene(scene or make_scene(), tmp_path / "s")
    doc = json.loads(path.read_text())
    mutate(doc)
    path.write_text(json.dumps(doc))
    return path


def _write_arrays(tmp_path: Path, arrays: dict[str, np.ndarray], manifest: dict[str, Any] | None = None) -> Path:
    """A third-party writer: valid JSON whose safetensors file holds ``arrays`` (hash updated to match)."""
    path = save_scene(make_scene(), tmp_path / "s")
    st = tmp_path / "s.safetensors"
    save_file(arrays, str(st))
    doc = json.loads(path.read_text())
    doc["arrays_sha256"] = hashlib.sha256(st.read_bytes()).hexdigest()
    doc["arrays"] = (
        manifest
        if manifest is not None
        else {k: {"shape": list(v.shape), "dtype": "float32"} for k, v in arrays.items()}
    )
    path.write_text(json.dumps(doc))
    return path


def test_error_missing_field(tmp_path: Path) -> None:
    path = _write_doc(tmp_path, lambda d: d["objects"][2].pop("asset_id"))
    with pytest.raises(
        MemoryFormatError, match=r"s\.json: objects\[2\]: missing field\(s\) \['asset_id'\].*Fix:"
    ) as ei:
        load_scene(path)
    assert str(tmp_path) in str(ei.value)


def test_error_extra_field_suggests_name(tmp_path: Path) -> None:
    path = _write_doc(tmp_path, lambda d: d["objects"][0].update(captoin="x"))
    with pytest.raises(MemoryFormatError, match=r"unknown field\(s\) 'captoin' \(did you mean 'caption'\?\)"):
        load_scene(path)


def test_error_extra_top_level_field(tmp_path: Path) -> None:
    path = _write_doc(tmp_path, lambda d: d.update(colour="red"))
    with pytest.raises(MemoryFormatError, match=r"unknown field\(s\) 'colour'.*put free-form data in 'meta'"):
        load_scene(path)


def test_error_wrong_rows(tmp_path: Path) -> None:
    scene = make_scene()
    scene.arrays["visual"] = scene.arrays["visual"][:3]
    with pytest.raises(MemoryFormatError, match=r"arrays\['visual'\]: has 3 rows but the scene has 4 objects"):
        save_scene(scene, tmp_path / "s")
    assert not (tmp_path / "s.json").exists() and not (tmp_path / "s.safetensors").exists()


def test_error_wrong_rows_on_load(tmp_path: Path) -> None:
    path = _write_arrays(tmp_path, {"visual": np.zeros((3, 8), np.float32)})
    with pytest.raises(MemoryFormatError, match=r"arrays\['visual'\]\.shape: has 3 rows but the scene has 4 objects"):
        load_scene(path)


def test_error_not_2d(tmp_path: Path) -> None:
    scene = make_scene()
    scene.arrays["visual"] = np.zeros(4, np.float32)
    with pytest.raises(MemoryFormatError, match=r"has shape \(4,\), not 2-D.*\[n_objects, 1\]"):
        save_scene(scene, tmp_path / "s")


def test_error_manifest_mismatch_names(tmp_path: Path) -> None:
    arrays = {"visual": np.zeros((4, 8), np.float32)}
    manifest = {"visual": {"shape": [4, 8], "dtype": "float32"}, "text": {"shape": [4, 5], "dtype": "float32"}}
    path = _write_arrays(tmp_path, arrays, manifest)
    with pytest.raises(MemoryFormatError, match=r"do not match the manifest.*missing: \['text'\]"):
        load_scene(path)


def test_error_manifest_mismatch_shape(tmp_path: Path) -> None:
    path = _write_arrays(
        tmp_path, {"visual": np.zeros((4, 8), np.float32)}, {"visual": {"shape": [4, 9], "dtype": "float32"}}
    )
    with pytest.raises(MemoryFormatError, match=r"has shape \[4, 8\] but the manifest says \[4, 9\]"):
        load_scene(path)


def test_error_nan_on_save(tmp_path: Path) -> None:
    scene = make_scene()
    scene.arrays["text"][2, 1] = np.nan
    with pytest.raises(MemoryFormatError, match=r"arrays\['text'\]: has 1 NaN/inf value\(s\) in row\(s\) \[2\]"):
        save_scene(scene, tmp_path / "s")


def test_error_inf_on_load(tmp_path: Path) -> None:
    bad = np.zeros((4, 8), np.float32)
    bad[1, 0] = np.inf
    with pytest.raises(MemoryFormatError, match=r"s\.safetensors: arrays\['visual'\]: has 1 NaN/inf"):
        load_scene(_write_arrays(tmp_path, {"visual": bad}))


def test_error_float64_overflow_becomes_inf(tmp_path: Path) -> None:
    scene = make_scene()
    scene.arrays["visual"] = np.full((4, 8), 1e300)
    with pytest.raises(MemoryFormatError, match="beyond the float32 range"):
        save_scene(scene, tmp_path / "s")


def test_error_integer_array_rejected(tmp_path: Path) -> None:
    scene = make_scene()
    scene.arrays["visual"] = np.zeros((4, 8), np.int64)
    with pytest.raises(MemoryFormatError, match=r"dtype int64 \(rejected"):
        save_scene(scene, tmp_path / "s")


def test_error_non_float32_in_file_rejected(tmp_path: Path) -> None:
    path = _write_arrays(tmp_path, {"visual": np.zeros((4, 8), np.float64)})
    with pytest.raises(MemoryFormatError, match=r"dtype float64 \(rejected on load"):
        load_scene(path)


def test_error_duplicate_object_ids(tmp_path: Path) -> None:
    scene = make_scene()
    scene.objects[3].object_id = "o1"
    with pytest.raises(
        MemoryFormatError, match=r"objects\[3\] \(object_id 'o1'\)\.object_id: duplicate object id 'o1'"
    ):
        save_scene(scene, tmp_path / "s")


def test_error_unknown_attribute_suggests_close_name(tmp_path: Path) -> None:
    scene = make_scene()
    scene.objects[0].labels["mat_wod"] = True
    with pytest.raises(MemoryFormatError, match=r"labels: Unknown attribute 'mat_wod'\. Did you mean 'mat_wood'"):
        save_scene(scene, tmp_path / "s")


def test_error_label_not_bool(tmp_path: Path) -> None:
    path = _write_doc(tmp_path, lambda d: d["objects"][0]["labels"].update(cat_chair=1))
    with pytest.raises(MemoryFormatError, match=r"labels\['cat_chair'\]: must be true or false, got 1"):
        load_scene(path)


def test_error_edge_to_unknown_object(tmp_path: Path) -> None:
    scene = make_scene()
    scene.edges.append(Edge("o0", "near", "o99"))
    with pytest.raises(MemoryFormatError, match=r"edges\[2\]\.object: refers to unknown object id 'o99'"):
        save_scene(scene, tmp_path / "s")


def test_error_undeclared_room(tmp_path: Path) -> None:
    scene = make_scene()
    scene.objects[1].room = "kitchen"
    with pytest.raises(
        MemoryFormatError, match=r"room: refers to room 'kitchen'.*declared: \['r0', 'r1'\].*add the room"
    ):
        save_scene(scene, tmp_path / "s")


def test_error_wrong_types(tmp_path: Path) -> None:
    scene = make_scene()
    scene.objects[0].center = (1.0, "2", 3.0)  # type: ignore[assignment]
    with pytest.raises(MemoryFormatError, match=r"center: must be a list of 3 numbers"):
        save_scene(scene, tmp_path / "s")
    scene = make_scene()
    scene.objects[0].caption = None  # type: ignore[assignment]
    with pytest.raises(MemoryFormatError, match=r"caption: must be a string, got NoneType"):
        save_scene(scene, tmp_path / "s")
    path = _write_doc(tmp_path, lambda d: d.update(objects={}))
    with pytest.raises(MemoryFormatError, match="objects: must be a list"):
        load_scene(path)


def test_error_meta_not_json(tmp_path: Path) -> None:
    scene = make_scene()
    scene.meta["when"] = {1, 2}
    with pytest.raises(MemoryFormatError, match=r"meta\['when'\]: is not JSON-serialisable \(set\)"):
        save_scene(scene, tmp_path / "s")


def test_error_nan_in_json_rejected(tmp_path: Path) -> None:
    path = save_scene(make_scene(), tmp_path / "s")
    path.write_text(path.read_text().replace('"center": [0.0,', '"center": [NaN,', 1))
    with pytest.raises(MemoryFormatError, match=r"is not valid JSON .*NaN"):
        load_scene(path)


def test_error_unsafe_scene_id(tmp_path: Path) -> None:
    with pytest.raises(MemoryFormatError, match="is not a safe file name"):
        save_scene(make_scene("../escape"), tmp_path / "s")


def test_error_torn_pair_detected(tmp_path: Path) -> None:
    path = save_scene(make_scene(), tmp_path / "s")
    save_scene(make_scene(seed=5), tmp_path / "other")
    (tmp_path / "s.safetensors").write_bytes((tmp_path / "other.safetensors").read_bytes())
    with pytest.raises(MemoryFormatError, match="does not match arrays_sha256"):
        load_scene(path)


def test_error_wrong_version(tmp_path: Path) -> None:
    path = _write_doc(tmp_path, lambda d: d.update(version=2))
    with pytest.raises(MemoryFormatError, match="this build reads version 1"):
        load_scene(path)


# ------------------------------------------------------------------------------------------------ atomicity
def test_failed_save_leaves_previous_version_intact(tmp_path: Path) -> None:
    store = MemoryStore.create(tmp_path)
    good = make_scene("a")
    store.save(good)
    files = {p.name: p.read_bytes() for p in (tmp_path / "scenes").iterdir()}
    index = (tmp_path / "memory.json").read_bytes()
    bad = copy.deepcopy(good)
    bad.arrays["visual"][0, 0] = np.nan
    with pytest.raises(MemoryFormatError):
        store.save(bad)
    assert {p.name: p.read_bytes() for p in (tmp_path / "scenes").iterdir()} == files  # no temp files left either
    assert (tmp_path / "memory.json").read_bytes() == index
    assert_same_scene(good, MemoryStore(tmp_path).load("a"))


def test_failed_write_leaves_previous_file_and_no_temp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import frame_retrieval.memory.store as store_mod

    path = save_scene(make_scene(), tmp_path / "s")
    before = path.read_bytes()

    def boom(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(store_mod.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_scene(make_scene(n=2), tmp_path / "s")
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json", "s.safetensors"]
    assert_same_scene(make_scene(), load_scene(path))


def test_save_many_indexes_scenes_written_before_a_failure(tmp_path: Path) -> None:
    store = MemoryStore.create(tmp_path)
    bad = make_scene("bad")
    bad.edges.append(Edge("o0", "on", "ghost"))
    with pytest.raises(MemoryFormatError, match="ghost"):
        store.save_many([make_scene("ok"), bad])
    again = MemoryStore(tmp_path)
    assert again.scene_ids() == ["ok"]
    assert again.load("ok").n_objects == 4


# ------------------------------------------------------------------------------------------------ incremental editing
def test_add_objects_appends_nodes_and_rows(tmp_path: Path) -> None:
    scene = make_scene()
    before = {k: v.copy() for k, v in scene.arrays.items()}
    new = [ObjectNode("n1", "asset_x", "Sofa", room="r1"), ObjectNode("n2", "asset_y", "Bed")]
    rows: dict[str, np.ndarray] = {
        "visual": np.ones((2, 8)),
        "text": np.full((2, 5), 2.0, np.float32),
        "cache.abc123": np.zeros((2, 3), np.float32),
    }
    idx = scene.add_objects(new, rows)
    assert list(idx) == [4, 5]
    assert scene.object_ids == ["o0", "o1", "o2", "o3", "n1", "n2"]
    assert scene.arrays["visual"].shape == (6, 8) and scene.arrays["visual"].dtype == np.float32
    np.testing.assert_array_equal(scene.arrays["visual"][:4], before["visual"])
    np.testing.assert_array_equal(scene.arrays["visual"][4:], 1.0)
    np.testing.assert_array_equal(scene.arrays["cache.abc123"][4:], 0.0)
    assert scene.index_of("n2") == 5
    back = load_scene(save_scene(scene, tmp_path / "s"))
    assert_same_scene(scene, back)


def test_add_objects_errors_leave_scene_unchanged() -> None:
    scene = make_scene()
    n0, arrays0 = scene.n_objects, {k: v.copy() for k, v in scene.arrays.items()}
    node = [ObjectNode("n1", "a", "Sofa")]
    ok_rows = {"visual": np.ones((1, 8)), "text": np.ones((1, 5)), "cache.abc123": np.ones((1, 3))}
    with pytest.raises(ValueError, match=r"no rows for array\(s\) \['cache\.abc123'\]"):
        scene.add_objects(node, {"visual": np.ones((1, 8)), "text": np.ones((1, 5))})
    with pytest.raises(ValueError, match="does not have"):
        scene.add_objects(node, {**ok_rows, "extra": np.ones((1, 2))})
    with pytest.raises(ValueError, match="have 7 columns"):
        scene.add_objects(node, {**ok_rows, "visual": np.ones((1, 7))})
    with pytest.raises(ValueError, match=r"shape \(2, 8\); expected \[1, d\]"):
        scene.add_objects(node, {**ok_rows, "visual": np.ones((2, 8))})
    with pytest.raises(ValueError, match="already in the scene"):
        scene.add_objects([ObjectNode("o2", "a", "Sofa")], ok_rows)
    with pytest.raises(ValueError, match="appears twice"):
        scene.add_objects(
            [ObjectNode("n1", "a", "x"), ObjectNode("n1", "b", "y")],
            {k: np.ones((2, v.shape[1])) for k, v in scene.arrays.items()},
        )
    assert scene.n_objects == n0
    for k, v in arrays0.items():
        np.testing.assert_array_equal(scene.arrays[k], v)


def test_add_objects_to_empty_scene_may_create_arrays() -> None:
    scene = Scene("empty")
    scene.add_objects([ObjectNode("a", "x", "Chair")], {"visual": np.ones((1, 4))})
    assert scene.arrays["visual"].shape == (1, 4) and scene.arrays["visual"].dtype == np.float32


def test_remove_objects_drops_rows_and_edges(tmp_path: Path) -> None:
    scene = make_scene()
    vis = scene.arrays["visual"].copy()
    kept = scene.remove_objects(["o0", "o3"])
    assert kept.tolist() == [1, 2]
    assert scene.object_ids == ["o1", "o2"]
    np.testing.assert_array_equal(scene.arrays["visual"], vis[[1, 2]])
    assert all(a.shape[0] == 2 for a in scene.arrays.values())
    assert scene.edges == []  # both edges touched o0
    assert_same_scene(scene, load_scene(save_scene(scene, tmp_path / "s")))
    with pytest.raises(KeyError, match="no object"):
        scene.remove_objects(["o1", "nope"])
    assert scene.object_ids == ["o1", "o2"]

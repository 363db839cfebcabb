"""Tests of the own-scene-graph importers: plain JSON, ConceptGraphs pickles and the restricted unpickler."""

from __future__ import annotations

import copy
import gzip
import json
import os
import pickle
import sys
import types
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.importers import _restricted_pickle
from frame_retrieval.importers.conceptgraphs import (
    box_from_points,
    import_conceptgraphs,
    load_captions,
    majority_class,
    read_conceptgraphs,
)
from frame_retrieval.importers.plain_json import (
    SceneGraphFormatError,
    derive_labels,
    import_scene_graphs,
    read_scene_graphs,
)
from frame_retrieval.memory.db import export_folder, open_reader
from frame_retrieval.vocab import FINE_CATEGORIES, MATERIALS, SUPER_CATEGORIES

ENC = "hashing:64"


def _doc() -> dict[str, Any]:
    """A small two-scene document exercising every field."""
    return {
        "scenes": [
            {
                "scene_id": "flat_1",
                "meta": {"recorded": "2024-05-01"},
                "rooms": [{"room_id": "living", "room_type": "living_room"}, {"room_id": "hall", "room_type": "hall"}],
                "objects": [
                    {
                        "object_id": "sofa",
                        "category": "Sofa",
                        "asset_id": "ikea_kivik",
                        "caption": "A grey three-seat fabric sofa with oak legs.",
                        "short_caption": "grey sofa",
                        "center": [1.0, 2.0, 0.45],
                        "size": [0.9, 2.1, 0.9],
                        "room": "living",
                        "materials": ["grey fabric", "oak wood"],
                        "visual": [0.1, 0.2, 0.3, 0.4],
                        "extra": {"colour": "grey"},
                    },
                    {
                        "object_id": "lamp",
                        "category": "floor lamp",
                        "caption": "A tall brushed metal floor lamp.",
                        "center": [3.0, 2.0, 0.8],
                        "size": [0.4, 0.4, 1.6],
                        "room": "living",
                        "labels": {"mat_metal": True, "size_tall": False},
                        "visual": [0.5, 0.6, 0.7, 0.8],
                    },
                    {
                        "object_id": "thing",
                        "category": "gizmo",
                        "center": [0.0, 0.0, 0.1],
                        "size": [0.3, 0.2, 0.2],
                        "room": "hall",
                        "labels": {"cat_chair": True},
                        "visual": [1.0, 0.0, 0.0, 0.0],
                    },
                ],
                "edges": [["lamp", "near", "sofa"], {"subject": "thing", "relation": "near", "object": "lamp"}],
            },
            {
                "scene_id": "flat_2",
                "objects": [
                    {
                        "object_id": "rug",
                        "category": "rug",
                        "short_caption": "striped rug",
                        "center": [0.0, 0.0, 0.005],
                        "size": [2.0, 1.4, 0.01],
                        "visual": [0.0, 0.0, 1.0, 0.0],
                    }
                ],
            },
        ]
    }


def _write(tmp_path: Path, doc: Any, name: str = "scenes.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(doc), encoding="utf-8")
    return p


# ---------------------------------------------------------------------------------------------- derive_labels
def test_derive_labels_width_is_the_larger_horizontal_extent() -> None:
    a = derive_labels("rug", (0.5, 1.6, 0.05))
    b = derive_labels("rug", (1.6, 0.5, 0.05))
    assert a == b
    assert a["size_wide"] and a["size_low"] and a["size_large"] and not a["size_tall"]
    assert a["cat_carpet"] and a["super_floor_covering"]
    assert not any(k.startswith("mat_") for k in a)  # no materials given: unknown


def test_derive_labels_materials_closed_world_only_when_all_recognised() -> None:
    closed = derive_labels("chair", (0.5, 0.5, 0.9), ["oak wood", "glass"])
    assert {m: closed[m] for m in MATERIALS} == {m: m == "mat_wood" for m in MATERIALS}
    open_ = derive_labels("chair", (0.5, 0.5, 0.9), ["oak wood", "Material_017"])
    assert open_["mat_wood"] is True and "mat_metal" not in open_


def test_derive_labels_explicit_fine_category_keeps_categories_consistent() -> None:
    lab = derive_labels("table", (1.0, 1.0, 0.75), explicit={"cat_chair": True})
    assert lab["cat_chair"] and not lab["cat_table"]
    assert lab["super_seating_furniture"] and not lab["super_support_furniture"]


# ---------------------------------------------------------------------------------------------- JSON round trip
def test_json_round_trip(tmp_path: Path) -> None:
    src = _write(tmp_path, _doc())
    report = import_scene_graphs(src, tmp_path / "mem", text_encoder=ENC)
    assert report.objects_per_scene == {"flat_1": 3, "flat_2": 1}
    assert report.arrays == {"visual": [4, 4], "text": [4, 64]}
    assert report.explicit_labels == 2 and report.captions_found == 3 and report.captions_missing == 1

    store = open_reader(tmp_path / "mem")
    assert store.scene_ids() == ["flat_1", "flat_2"]
    assert store.meta["source"] == "plain-json" and store.meta["text_encoder"] == "hashing:64"
    s = store.load("flat_1")
    assert [r.room_id for r in s.rooms] == ["living", "hall"] and s.rooms[0].room_type == "living_room"
    assert [(e.subject, e.relation, e.object) for e in s.edges] == [("lamp", "near", "sofa"), ("thing", "near", "lamp")]
    assert s.meta["recorded"] == "2024-05-01" and s.meta["source"] == "plain-json"

    sofa, lamp, thing = s.objects
    assert sofa.asset_id == "ikea_kivik" and lamp.asset_id == "flat_1:lamp"
    assert sofa.center == (1.0, 2.0, 0.45) and sofa.size == (0.9, 2.1, 0.9) and sofa.room == "living"
    assert sofa.caption.startswith("A grey") and sofa.short_caption == "grey sofa"
    assert sofa.extra == {"colour": "grey", "materials": ["grey fabric", "oak wood"]}
    # derived: category, super, size (width = 2.1, the larger horizontal side), materials
    assert sofa.labels["cat_couch"] and sofa.labels["super_seating_furniture"]
    assert sofa.labels["size_wide"] and sofa.labels["size_large"]
    assert sofa.labels["mat_fabric"] and sofa.labels["mat_wood"] and sofa.labels["mat_metal"] is False
    # explicit labels win; derived ones stay for the rest; captions are never read ("metal" in the caption)
    assert lamp.labels["mat_metal"] is True and lamp.labels["size_tall"] is False
    assert lamp.labels["cat_floor_lamp"] and lamp.labels["super_lighting"]
    assert [a for a in lamp.labels if a.startswith("mat_")] == ["mat_metal"]
    assert thing.labels["cat_chair"] and thing.labels["super_seating_furniture"]
    assert sum(thing.labels[c] for c in FINE_CATEGORIES) == 1 and sum(thing.labels[c] for c in SUPER_CATEGORIES) == 1

    np.testing.assert_allclose(s.array("visual"), np.array([[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 0.8], [1.0, 0.0, 0.0, 0.0]]), rtol=1e-6)
    text = s.array("text")
    assert text.shape == (3, 64) and text.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(text, axis=1), [1.0, 1.0, 0.0], atol=1e-5)  # "thing": no caption
    # a caption-less object is encoded from its short caption
    rug = store.load("flat_2").objects[0]
    assert np.linalg.norm(store.load("flat_2").array("text")[0]) > 0.9 and rug.labels["cat_carpet"]


def test_json_lines_and_folder_variants(tmp_path: Path) -> None:
    scenes = _doc()["scenes"]
    jl = tmp_path / "scenes.jsonl"
    jl.write_text("\n".join(json.dumps(s) for s in scenes) + "\n\n", encoding="utf-8")
    folder = tmp_path / "folder"
    folder.mkdir()
    for s in scenes:
        (folder / f"{s['scene_id']}.json").write_text(json.dumps(s), encoding="utf-8")
    a, _ = read_scene_graphs(jl)
    b, _ = read_scene_graphs(folder)
    c, _ = read_scene_graphs(_write(tmp_path, _doc()))
    assert [s.scene_id for s in a] == [s.scene_id for s in b] == [s.scene_id for s in c] == ["flat_1", "flat_2"]
    assert [o.labels for o in a[0].objects] == [o.labels for o in c[0].objects]
    bad = copy.deepcopy(scenes[1])
    bad["objects"][0]["size"] = "big"
    jl.write_text(json.dumps(scenes[0]) + "\n" + json.dumps(bad) + "\n", encoding="utf-8")
    with pytest.raises(SceneGraphFormatError, match=r"line 2 \(scene_id 'flat_2'\)\.objects\[0\] \(object_id 'rug'\)\.size"):
        read_scene_graphs(jl)


def test_no_captions_means_no_text_array_and_no_encoder(tmp_path: Path) -> None:
    doc = _doc()
    for s in doc["scenes"]:
        for o in s["objects"]:
            o.pop("caption", None)
            o.pop("short_caption", None)
            o.pop("visual", None)
    # an invalid encoder spec proves the encoder is never loaded
    report = import_scene_graphs(_write(tmp_path, doc), tmp_path / "mem", text_encoder="not-an-encoder")
    assert report.arrays == {} and report.text_encoder is None
    assert any("no 'text' array" in n for n in report.notes)
    s = open_reader(tmp_path / "mem").load("flat_1")
    assert s.arrays == {} and s.meta["text_only"] is True


def _mutate(path: list[Any], value: Any) -> dict[str, Any]:
    doc = _doc()
    cur: Any = doc
    for k in path[:-1]:
        cur = cur[k]
    if value is _DELETE:
        del cur[path[-1]]
    else:
        cur[path[-1]] = value
    return doc


_DELETE = object()
_O = ["scenes", 0, "objects"]
_SOFA = "scenes[0] (scene_id 'flat_1').objects[0] (object_id 'sofa')"


@pytest.mark.parametrize(
    ("path", "value", "expected"),
    [
        (["version"], 1, "top level: unknown field 'version'"),
        (["scenes"], {}, "top level.scenes: must be a list"),
        (["scenes", 0, "scene_id"], "../evil", "scenes[0].scene_id: '../evil' is not a safe file name"),
        (["scenes", 1, "scene_id"], "flat_1", "scenes[1].scene_id: duplicate scene id 'flat_1'"),
        (["scenes", 0, "objekts"], [], "scenes[0] (scene_id 'flat_1'): unknown field 'objekts' (did you mean 'objects'?)"),
        (["scenes", 0, "rooms", 1, "room_id"], "living", "rooms[1].room_id: duplicate room id 'living'"),
        ([*_O, 0, "object_id"], _DELETE, "scenes[0] (scene_id 'flat_1').objects[0]: missing required field 'object_id'"),
        ([*_O, 1, "object_id"], "sofa", "objects[1].object_id: duplicate object id 'sofa'"),
        ([*_O, 0, "categroy"], "x", f"{_SOFA}: unknown field 'categroy' (did you mean 'category'?)"),
        ([*_O, 0, "category"], "", f"{_SOFA}.category: must be a non-empty string"),
        ([*_O, 0, "center"], [1, 2], f"{_SOFA}.center: must be a list of 3 numbers"),
        ([*_O, 0, "center"], [1, 2, True], f"{_SOFA}.center: must be a list of 3 numbers"),
        ([*_O, 0, "size"], [1, -2, 1], f"{_SOFA}.size: has a negative extent"),
        ([*_O, 0, "size"], [0, 0, 0], f"{_SOFA}.size: is all zero"),
        ([*_O, 0, "room"], "kitchen", f"{_SOFA}.room: refers to room 'kitchen', which the scene does not declare"),
        ([*_O, 0, "materials"], "wood", f"{_SOFA}.materials: must be a list of non-empty material names"),
        ([*_O, 0, "labels"], {"mat_wod": True}, f"{_SOFA}.labels: Unknown attribute 'mat_wod'. Did you mean 'mat_wood'?"),
        ([*_O, 0, "labels"], {"mat_wood": 1}, f"{_SOFA}.labels['mat_wood']: must be true or false"),
        ([*_O, 0, "labels"], [], f"{_SOFA}.labels: must be a JSON object"),
        ([*_O, 0, "visual"], _DELETE, "object_id 'sofa'.visual: is missing while other objects give one"),
        ([*_O, 0, "visual"], [1.0, 2.0], "object_id 'sofa'.visual: has 2 numbers, the other objects 4"),
        ([*_O, 0, "visual"], [], f"{_SOFA}.visual: must be a non-empty list of finite numbers"),
        ([*_O, 0, "extra"], [], f"{_SOFA}.extra: must be a JSON object"),
        (["scenes", 0, "edges", 0], ["lamp", "near", "sofaa"], "edges[0]: refers to unknown object id(s) ['sofaa']"),
        (["scenes", 0, "edges", 0], ["lamp", "near"], "edges[0]: must be [subject, relation, object]"),
        (["scenes", 0, "edges", 0], ["lamp", "", "sofa"], "edges[0][1] (relation): must be a non-empty string"),
    ],
)
def test_validation_errors(tmp_path: Path, path: list[Any], value: Any, expected: str) -> None:
    src = _write(tmp_path, _mutate(path, value))
    with pytest.raises(SceneGraphFormatError) as info:
        import_scene_graphs(src, tmp_path / "mem", text_encoder=ENC)
    msg = str(info.value)
    assert expected in msg, msg
    assert "Fix:" in msg and str(src) in msg
    assert not (tmp_path / "mem").exists()  # nothing written


def test_validation_reports_every_problem_and_bad_json(tmp_path: Path) -> None:
    doc = _mutate([*_O, 0, "size"], [1, -2, 1])
    doc["scenes"][0]["objects"][1]["center"] = "here"
    with pytest.raises(SceneGraphFormatError) as info:
        read_scene_graphs(_write(tmp_path, doc))
    assert len(info.value.problems) == 2
    p = tmp_path / "broken.json"
    p.write_text('{"scenes": [\n  {"scene_id": "a",}\n]}', encoding="utf-8")
    with pytest.raises(SceneGraphFormatError, match=r"not valid JSON: .* at line 2"):
        read_scene_graphs(p)
    p.write_text('{"scenes": [{"scene_id": "a", "objects": [{"object_id": "o", "category": "c", '
                 '"center": [NaN, 0, 0], "size": [1, 1, 1]}]}]}', encoding="utf-8")
    with pytest.raises(SceneGraphFormatError, match="NaN"):
        read_scene_graphs(p)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_scene_graphs(tmp_path / "nope.json")


def test_out_folder_rules_force_and_append(tmp_path: Path) -> None:
    src = _write(tmp_path, _doc())
    out = tmp_path / "mem"
    import_scene_graphs(src, out, text_encoder=ENC)
    assert (out / "memory.db").is_file() and not (out / "memory.json").exists()  # the database store
    with pytest.raises(FileExistsError, match=r"already holds a memory.*--force.*--append"):
        import_scene_graphs(src, out, text_encoder=ENC)
    import_scene_graphs(src, out, text_encoder=ENC, force=True)
    assert open_reader(out).scene_ids() == ["flat_1", "flat_2"]

    extra = {"scenes": [copy.deepcopy(_doc()["scenes"][1])]}
    extra["scenes"][0]["scene_id"] = "flat_3"
    import_scene_graphs(_write(tmp_path, extra, "extra.json"), out, text_encoder=ENC, append=True)
    assert open_reader(out).scene_ids() == ["flat_1", "flat_2", "flat_3"]
    with pytest.raises(FileExistsError, match=r"already holds scene\(s\) \['flat_3'\]"):
        import_scene_graphs(tmp_path / "extra.json", out, text_encoder=ENC, append=True)
    with pytest.raises(ValueError, match=r"array 'text' is d=64 .* but d=32"):
        import_scene_graphs(tmp_path / "extra.json", out, text_encoder="hashing:32", append=True, force=True)
    other = tmp_path / "notmem"
    other.mkdir()
    (other / "x.txt").write_text("x")
    with pytest.raises(FileExistsError, match=r"holds no memory \(memory\.db or memory\.json\)"):
        import_scene_graphs(src, other, text_encoder=ENC, force=True)


def test_writers_move_an_old_folder_memory_to_the_database(tmp_path: Path) -> None:
    """A folder holding a JSON + safetensors memory (what importers wrote before the database store): without
    --force/--append it is refused; --append writes its scenes and the new ones into memory.db in one creation;
    --force keeps only the new ones; either way memory.json and scenes/ are gone afterwards."""
    src = _write(tmp_path, _doc())
    for mode in ("append", "force"):
        db_first = tmp_path / f"db-{mode}"
        import_scene_graphs(src, db_first, text_encoder=ENC)
        with open_reader(db_first) as store:
            old = export_folder(store, tmp_path / f"old-{mode}")
        with pytest.raises(FileExistsError, match=r"holds a memory \(the JSON \+ safetensors folder format\)"):
            import_scene_graphs(src, old, text_encoder=ENC)
        extra = {"scenes": [copy.deepcopy(_doc()["scenes"][1])]}
        extra["scenes"][0]["scene_id"] = "flat_3"
        import_scene_graphs(_write(tmp_path, extra, f"extra-{mode}.json"), old, text_encoder=ENC,
                            **{mode: True})
        assert (old / "memory.db").is_file()
        assert not (old / "memory.json").exists() and not (old / "scenes").exists()
        with open_reader(old) as store:
            want = ["flat_1", "flat_2", "flat_3"] if mode == "append" else ["flat_3"]
            assert store.scene_ids() == want
            assert store.load("flat_3").n_objects == len(extra["scenes"][0]["objects"])


# ---------------------------------------------------------------------------------------------- restricted pickle
class _Evil:
    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (os.system, ("touch PWNED_BY_PICKLE",))


def test_restricted_pickle_loads_plain_data(tmp_path: Path) -> None:
    data = {
        "a": np.arange(6, dtype=np.float32).reshape(2, 3),
        "m": np.array([True, False]),
        "s": np.float64(2.5),
        "o": OrderedDict(x=[1, (2, 3)], y={4, 5}, z=frozenset({6})),
        "b": b"\x00\x01",
        "n": None,
    }
    for proto in (2, 4, 5):
        for gz in (False, True):
            p = tmp_path / f"d{proto}{gz}.pkl"
            raw = pickle.dumps(data, protocol=proto)
            p.write_bytes(gzip.compress(raw) if gz else raw)
            got = _restricted_pickle.load(p)
            np.testing.assert_array_equal(got["a"], data["a"])
            assert got["a"].dtype == np.float32 and got["m"].dtype == bool
            assert got["s"] == 2.5 and got["o"] == data["o"] and got["b"] == b"\x00\x01" and got["n"] is None


def test_restricted_pickle_refuses_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "evil.pkl.gz"
    evil.write_bytes(gzip.compress(pickle.dumps({"objects": [_Evil()]})))
    with pytest.raises(_restricted_pickle.RestrictedUnpicklingError, match=r"refusing to load (posix|os|nt)\.system"):
        _restricted_pickle.load(evil, placeholders=_restricted_pickle.CONCEPTGRAPHS_PLACEHOLDERS)
    raw = b"cos\nsystem\n(S'touch PWNED_BY_PICKLE'\ntR."  # protocol 0, names os.system directly
    with pytest.raises(_restricted_pickle.RestrictedUnpicklingError, match=r"refusing to load os\.system"):
        _restricted_pickle.loads(raw)
    with pytest.raises(_restricted_pickle.RestrictedUnpicklingError, match=r"refusing to load builtins\.eval"):
        _restricted_pickle.loads(b"cbuiltins\neval\n(S'1+1'\ntR.")
    with pytest.raises(_restricted_pickle.RestrictedUnpicklingError, match=r"refusing to load builtins\.getattr"):
        _restricted_pickle.loads(pickle.dumps(getattr))
    with pytest.raises(_restricted_pickle.RestrictedUnpicklingError, match="not a readable pickle"):
        _restricted_pickle.loads(b"definitely not a pickle")
    assert not (tmp_path / "PWNED_BY_PICKLE").exists()
    # the CLI refuses it too, with the forbidden global named
    r = CliRunner().invoke(app, ["import", "conceptgraphs", "--pkl", str(evil), "--scene-id", "s", "--out",
                                 str(tmp_path / "mem"), "--text-encoder", ENC])
    assert r.exit_code == 2 and "refusing to load" in r.output and "system" in r.output
    assert not (tmp_path / "PWNED_BY_PICKLE").exists() and not (tmp_path / "mem").exists()


def _fake_omegaconf(monkeypatch: pytest.MonkeyPatch) -> type:
    """A stand-in ``omegaconf.dictconfig.DictConfig`` whose code must never run on load."""
    pkg = types.ModuleType("omegaconf")
    mod = types.ModuleType("omegaconf.dictconfig")

    class DictConfig:
        def __init__(self, content: dict[str, Any]) -> None:
            self.__dict__["_content"] = content

        def __setstate__(self, state: Any) -> None:  # pragma: no cover - must not be called
            raise AssertionError("DictConfig code ran during a restricted load")

        def __reduce__(self) -> Any:
            return (DictConfig, (self.__dict__["_content"],), {"_content": self.__dict__["_content"]})

    DictConfig.__module__ = "omegaconf.dictconfig"
    DictConfig.__qualname__ = "DictConfig"
    mod.DictConfig = DictConfig  # type: ignore[attr-defined]
    pkg.dictconfig = mod  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "omegaconf", pkg)
    monkeypatch.setitem(sys.modules, "omegaconf.dictconfig", mod)
    return DictConfig


def test_placeholders_only_when_asked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg_cls = _fake_omegaconf(monkeypatch)
    p = tmp_path / "cfg.pkl"
    p.write_bytes(pickle.dumps({"cfg": cfg_cls({"dataset_root": Path("/data/replica")}), "x": np.zeros(2)}))
    with pytest.raises(_restricted_pickle.RestrictedUnpicklingError, match=r"refusing to load omegaconf\.dictconfig"):
        _restricted_pickle.load(p)
    data, used = _restricted_pickle.load_with_placeholders(p, ("omegaconf", "pathlib"))
    assert isinstance(data["cfg"], _restricted_pickle.Placeholder)
    assert data["cfg"].qualname == "omegaconf.dictconfig.DictConfig"
    assert used["omegaconf.dictconfig.DictConfig"] == 1 and any(k.startswith("pathlib.") for k in used)


# ---------------------------------------------------------------------------------------------- ConceptGraphs
def _corners(center: tuple[float, float, float], size: tuple[float, float, float]) -> np.ndarray:
    c, h = np.asarray(center), np.asarray(size) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return c + signs * h


def _cg_map(monkeypatch: pytest.MonkeyPatch | None = None) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    pts = rng.uniform([1.0, 1.0, 0.0], [1.5, 1.4, 1.6], size=(200, 3))
    pts[0], pts[1] = [1.0, 1.0, 0.0], [1.5, 1.4, 1.6]
    objects: list[dict[str, Any]] = [
        {  # bbox corners, majority class 'sofa'
            "class_name": ["sofa", "chair", "sofa", None, "chair", "sofa"],
            "class_id": [3, 1, 3],
            "clip_ft": rng.normal(size=8).astype(np.float32),
            "text_ft": rng.normal(size=(1, 5)).astype(np.float32),
            "bbox_np": _corners((2.0, 1.0, 0.45), (2.2, 0.9, 0.9)),
            "pcd_np": rng.normal(size=(50, 3)),
            "num_detections": 12,
            "conf": [np.float32(0.9), np.float32(0.8)],
            "mask": [np.zeros((4, 4), bool)],
        },
        {  # points only; class from class_id via class_names
            "class_id": [2, 2, 0],
            "clip_ft": rng.normal(size=(1, 8)).astype(np.float16),
            "text_ft": rng.normal(size=5),
            "pcd_np": pts,
            "consolidated_caption": "A tall floor lamp.",
        },
        {  # no geometry: skipped
            "class_name": ["table"],
            "clip_ft": rng.normal(size=8),
        },
    ]
    data: dict[str, Any] = {"objects": objects, "bg_objects": None, "class_names": ["chair", "sofa", "floor lamp", "couch"],
                            "class_colors": {"0": [0.1, 0.2, 0.3]}}
    if monkeypatch is not None:
        data["cfg"] = _fake_omegaconf(monkeypatch)({"dataset_root": Path("/data/Replica"), "scene_id": "room0"})
    return data


def _save_map(tmp_path: Path, data: dict[str, Any], name: str = "full_pcd_test.pkl.gz") -> Path:
    p = tmp_path / name
    with gzip.open(p, "wb") as fh:
        pickle.dump(data, fh)
    return p


def test_majority_class_and_box() -> None:
    assert majority_class({"class_name": ["b", "a", "a", "b"]}, None) == "b"  # tie: earliest
    assert majority_class({"class_name": "lamp"}, None) == "lamp"
    assert majority_class({"class_id": [1, 0, 1]}, ["x", "y"]) == "y"
    assert majority_class({"class_id": [7]}, ["x"]) is None and majority_class({}, None) is None
    c, s = box_from_points(_corners((1.0, 2.0, 3.0), (0.5, 0.25, 2.0)))
    np.testing.assert_allclose(c, (1.0, 2.0, 3.0))
    np.testing.assert_allclose(s, (0.5, 0.25, 2.0))


def test_conceptgraphs_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    data = _cg_map(monkeypatch)
    pkl = _save_map(tmp_path, data)
    caps = tmp_path / "captions.json"
    caps.write_text(json.dumps({"0": {"caption": "A large grey sofa.", "object_tag": "sofa"}, "9": "nothing"}))
    report = import_conceptgraphs(pkl, "replica_room0", tmp_path / "mem", captions_file=caps, text_encoder=ENC)
    assert report.objects_per_scene == {"replica_room0": 2}
    assert report.skipped == {"no usable bbox_np or pcd_np": 1}
    assert report.missing == {"bbox_np": 2, "pcd_np": 1}  # obj_1: points only; obj_2: no geometry (skipped)
    assert report.arrays == {"visual": [2, 8], "clip_text": [2, 5], "text": [2, 64]}
    assert any("placeholders" in n and "omegaconf.dictconfig.DictConfig" in n for n in report.notes)
    assert any("name no imported object" in n for n in report.notes)

    s = open_reader(tmp_path / "mem").load("replica_room0")
    sofa, lamp = s.objects
    assert [sofa.object_id, lamp.object_id] == ["obj_0", "obj_1"] and sofa.asset_id == "replica_room0:obj_0"
    assert sofa.category == "sofa" and lamp.category == "floor lamp"
    np.testing.assert_allclose(sofa.center, (2.0, 1.0, 0.45), atol=1e-9)
    np.testing.assert_allclose(sofa.size, (2.2, 0.9, 0.9), atol=1e-9)
    np.testing.assert_allclose(lamp.center, (1.25, 1.2, 0.8), atol=1e-9)
    np.testing.assert_allclose(lamp.size, (0.5, 0.4, 1.6), atol=1e-9)
    assert sofa.extra["geometry"] == "bbox_np" and lamp.extra["geometry"] == "pcd_np"
    assert sofa.labels["cat_couch"] and sofa.labels["super_seating_furniture"] and sofa.labels["size_wide"]
    assert lamp.labels["cat_floor_lamp"] and lamp.labels["size_tall"]
    assert not any(a.startswith("mat_") for o in s.objects for a in o.labels)
    assert sofa.caption == "A large grey sofa." and sofa.short_caption == "sofa"
    assert lamp.caption == "A tall floor lamp."  # the object's own key when the captions file has none
    objs = data["objects"]
    np.testing.assert_allclose(s.array("visual")[0], objs[0]["clip_ft"], rtol=1e-6)
    np.testing.assert_allclose(s.array("visual")[1], objs[1]["clip_ft"].ravel().astype(np.float32), rtol=1e-3)
    np.testing.assert_allclose(s.array("clip_text")[0], objs[0]["text_ft"].ravel(), rtol=1e-6)
    assert s.meta["source"] == "conceptgraphs" and s.meta["up_axis"] == "z"


def test_conceptgraphs_missing_keys_and_up_axis(tmp_path: Path) -> None:
    data = _cg_map()
    del data["objects"][1]["clip_ft"]
    del data["objects"][0]["text_ft"]
    scene, report = read_conceptgraphs(_save_map(tmp_path, data), "s1")
    assert "visual" not in scene.arrays and "clip_text" not in scene.arrays
    assert report.missing["clip_ft"] == 1 and report.missing["text_ft"] == 1
    assert any("no 'visual' array written: 1 of 2 objects lack a usable clip_ft" in n for n in report.notes)
    # y up: (x, y, z) -> (x, -z, y), so the sofa's 0.9 m z extent becomes its y extent
    scene_y, _ = read_conceptgraphs(_save_map(tmp_path, _cg_map(), "y.pkl.gz"), "s1", up_axis="y")
    np.testing.assert_allclose(scene_y.objects[0].size, (2.2, 0.9, 0.9), atol=1e-9)
    np.testing.assert_allclose(scene_y.objects[0].center, (2.0, -0.45, 1.0), atol=1e-9)
    with pytest.raises(ValueError, match="no 'objects' list"):
        read_conceptgraphs(_save_map(tmp_path, {"foo": 1}, "empty.pkl.gz"), "s1")
    with pytest.raises(ValueError, match="not a safe scene id"):
        read_conceptgraphs(tmp_path / "y.pkl.gz", "../x")


def test_load_captions_forms(tmp_path: Path) -> None:
    p = tmp_path / "c.json"
    p.write_text(json.dumps([{"id": 0, "captions": ["", "a chair"], "object_tag": "chair"}, {"id": 2, "summary": "lamp"}]))
    assert load_captions(p) == {0: ("a chair", "chair"), 2: ("lamp", "")}
    p.write_text(json.dumps(["first", "second"]))
    assert load_captions(p) == {0: ("first", ""), 1: ("second", "")}
    p.write_text(json.dumps({"obj_3": "x"}))
    assert load_captions(p) == {3: ("x", "")}
    p.write_text(json.dumps([{"caption": "no id"}]))
    with pytest.raises(ValueError, match=r"entry \[0\] has no 'id'"):
        load_captions(p)
    p.write_text(json.dumps({"chair": "x"}))
    with pytest.raises(ValueError, match="not an object index"):
        load_captions(p)


# ---------------------------------------------------------------------------------------------- CLI
def test_cli_json_and_conceptgraphs(tmp_path: Path) -> None:
    runner = CliRunner()
    src = _write(tmp_path, _doc())
    out = tmp_path / "mem"
    args = ["import", "json", "--file", str(src), "--out", str(out), "--text-encoder", ENC]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "Imported 2 scene(s), 4 objects" in r.output and "flat_1: 3" in r.output
    assert "Labelled share per family" in r.output and "text: [4, 64]" in r.output and "visual: [4, 4]" in r.output
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "already holds a memory" in r.output
    r = runner.invoke(app, [*args, "--force", "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output)
    assert summary["objects"] == 4 and summary["arrays"]["text"] == [4, 64]
    bad = _write(tmp_path, _mutate([*_O, 0, "size"], [1, 1]), "bad.json")
    r = runner.invoke(app, ["import", "json", "--file", str(bad), "--out", str(tmp_path / "m2")])
    assert r.exit_code == 2 and "object_id 'sofa').size" in r.output and "Fix:" in r.output

    pkl = _save_map(tmp_path, _cg_map())
    cg_out = tmp_path / "cg"
    cg = ["import", "conceptgraphs", "--pkl", str(pkl), "--scene-id", "room0", "--text-encoder", ENC]
    r = runner.invoke(app, [*cg, "--out", str(cg_out)])
    assert r.exit_code == 0, r.output
    assert "Imported 1 scene(s), 2 objects" in r.output and "room0: 2" in r.output
    assert "visual: [2, 8]" in r.output and "no usable bbox_np or pcd_np: 1" in r.output
    r = runner.invoke(app, [*cg, "--out", str(cg_out), "--append"])
    assert r.exit_code == 2 and "already holds scene(s) ['room0']" in r.output
    r = runner.invoke(app, [*cg[:-4], "--scene-id", "room1", "--text-encoder", ENC, "--out", str(cg_out), "--append"])
    assert r.exit_code == 0, r.output
    assert open_reader(cg_out).scene_ids() == ["room0", "room1"]
    r = runner.invoke(app, [*cg, "--out", str(out), "--append"])  # a memory with other arrays
    assert r.exit_code == 2 and "Cannot append" in r.output
    r = runner.invoke(app, [*cg, "--out", str(tmp_path / "cg2"), "--up-axis", "x"])
    assert r.exit_code == 2 and "--up-axis must be 'z' or 'y'" in r.output


def _cli_append(file: str, out: str) -> None:
    """`frame import json --file F --out M --append` in a process of its own (exit code 0 or an exception)."""
    from frame_retrieval.cli.main import app as cli

    r = CliRunner().invoke(cli, ["import", "json", "--file", file, "--out", out, "--append", "--text-encoder", ENC])
    if r.exit_code != 0:
        raise SystemExit(f"import failed: {r.output}")


@pytest.mark.parametrize("existing", [False, True], ids=["new-memory", "existing-memory"])
def test_two_concurrent_cli_appends_keep_every_scene(tmp_path: Path, existing: bool) -> None:
    """Two `frame import json --append` runs at once into one memory (also into one that does not exist yet, where
    both race to create it) both exit 0 and every scene of both is stored."""
    import multiprocessing

    fork = multiprocessing.get_context("fork")
    for round_ in range(4):
        files = []
        for who in ("a", "b"):
            doc = _doc()
            for i, s in enumerate(doc["scenes"]):
                s["scene_id"] = f"{who}{round_}_{i}"
            files.append(str(_write(tmp_path, doc, f"{who}{round_}.json")))
        out = tmp_path / f"mem{round_}"
        if existing:
            seed = _doc()
            for i, s in enumerate(seed["scenes"]):
                s["scene_id"] = f"seed_{i}"
            import_scene_graphs(_write(tmp_path, seed, f"seed{round_}.json"), out, text_encoder=ENC)
        procs = [fork.Process(target=_cli_append, args=(f, str(out))) for f in files]
        for p in procs:
            p.start()
        for p in procs:
            p.join(120)
        assert [p.exitcode for p in procs] == [0, 0]
        with open_reader(out) as store:
            want = {f"{w}{round_}_{i}" for w in "ab" for i in range(2)} | ({"seed_0", "seed_1"} if existing else set())
            assert set(store.scene_ids()) == want
            assert store.check() == []


def test_derive_labels_an_unknown_category_leaves_category_labels_unknown() -> None:
    """A map's placeholder category ("unknown", as the ConceptGraphs importers write for an object without a tag)
    says nothing about the category: no cat_* / super_* label (not false), sizes still derived, explicit labels win."""
    for placeholder in ("unknown", "Unknown", "", "unlabeled"):
        got = derive_labels(placeholder, (2.0, 0.6, 2.1))
        assert not any(a.startswith(("cat_", "super_")) for a in got), (placeholder, got)
        assert got.get("size_tall") is True
    known = derive_labels("vase", (0.2, 0.2, 0.3))  # a real category outside the vocabulary: not a chair, etc.
    assert known["cat_chair"] is False
    explicit = derive_labels("unknown", (0.5, 0.5, 0.9), explicit={"cat_chair": True})
    assert explicit["cat_chair"] is True and explicit["super_seating_furniture"] is True

"""Tests of the hssd-mini importer on a two-house subset of the real files (skipped when the data is absent)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from frame_retrieval.attributes import size_labels
from frame_retrieval.cli.main import app
from frame_retrieval.importers.hssd_mini import (
    BUILDING_STRUCTURE,
    asset_key,
    base_asset,
    import_hssd_mini,
    is_structure,
    lookup_caption,
    object_from_detection,
    short_caption,
)
from frame_retrieval.memory.db import open_reader
from frame_retrieval.vocab import FAMILIES
from shared_data import SHARED_DATA

DATA = SHARED_DATA / "hssd-mini"
SCENES = DATA / "scenes"
CAPTIONS = DATA / "asset_captions.json"
#: A small house without multi-part assets and one with ``_part_N`` shelves.
HOUSES = ("102344193", "104348463_171513588")

pytestmark = pytest.mark.skipif(not CAPTIONS.is_file(), reason=f"hssd-mini data not found at {DATA}")


def _detections(house: str) -> list[dict[str, Any]]:
    return list(json.loads((SCENES / f"{house}.json").read_text())["detections"])


@pytest.fixture(scope="module")
def captions() -> dict[str, str]:
    return dict(json.loads(CAPTIONS.read_text()))


@pytest.fixture(scope="module")
def memory(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    out = tmp_path_factory.mktemp("hssd") / "memory"
    summary = import_hssd_mini(SCENES, CAPTIONS, out, text_encoder="hashing:64", scene_ids=HOUSES)
    return out, summary


def _objects(memory: tuple[Path, Any]) -> dict[str, Any]:
    store = open_reader(memory[0])
    return {sid: store.load(sid) for sid in store.scene_ids()}


# ---- pure helpers -------------------------------------------------------------------------------------------------


def test_short_caption_cuts_at_the_first_clause() -> None:
    assert short_caption("Modern coffee table with a grey marble top and a black base.") == "Modern coffee table"
    assert short_caption("Antique tealight holder, 9.5cm tall.") == "Antique tealight holder"
    assert short_caption("Sleek black floor lamp featuring a curved arm.") == "Sleek black floor lamp"
    # a comma after fewer than three words does not cut; a decimal point is not a sentence end
    assert short_caption("Modern, minimalist oak chair.") == "Modern, minimalist oak chair"
    assert short_caption("A 2.5m tall plant") == "A 2.5m tall plant"


def test_keys_and_structure_rules() -> None:
    assert asset_key("3d779b56904aafa1c8f2412e4f5e4c4460098bb0@0") == "3d779b56904aafa1c8f2412e4f5e4c4460098bb0"
    assert base_asset("abc_part_12") == "abc" and base_asset("abc") == "abc"
    assert {"wall", "window", "door", "balcony"} <= BUILDING_STRUCTURE
    assert is_structure({"id": "wall_003@1", "label": "shelves"})
    assert is_structure({"id": "x@0", "label": "Balcony"})
    assert not is_structure({"id": "x@0", "label": "wall_lamp"})
    caps = {"abc": "A wooden bookcase.", "d": ""}
    assert lookup_caption("abc_part_3", caps) == ("A wooden bookcase.", "part_base")
    assert lookup_caption("abc_part_3", caps, part_captions=False) == ("", "missing")
    assert lookup_caption("d", caps) == ("", "missing")


# ---- the import on real houses ------------------------------------------------------------------------------------


def test_structure_dropped_and_objects_counted(memory: tuple[Path, Any]) -> None:
    scenes = _objects(memory)
    summary = memory[1]
    assert sorted(scenes) == sorted(HOUSES)
    for house in HOUSES:
        dets = _detections(house)
        structure = [d for d in dets if is_structure(d)]
        assert structure, "these houses have walls and windows"
        sc = scenes[house]
        assert sc.n_objects == len(dets) - len(structure) == summary.objects_per_house[house]
        assert summary.structure_per_house[house] == len(structure)
        labels = {o.category.lower() for o in sc.objects}
        assert not labels & BUILDING_STRUCTURE
        assert not any(o.object_id.startswith("wall_") for o in sc.objects)
        assert sc.meta["text_only"] is True and sc.meta["synthetic"] is False
    store = open_reader(memory[0])
    assert store.meta["source"] == "hssd-mini" and store.meta["text_encoder"] == "hashing:64"


def test_captions_by_id_prefix(memory: tuple[Path, Any], captions: dict[str, str]) -> None:
    scenes = _objects(memory)
    summary = memory[1]
    n_exact = n_part = n_missing = 0
    for sc in scenes.values():
        for o in sc.objects:
            key = o.object_id.split("@", 1)[0]
            assert o.extra["caption_key"] == key
            if key in captions:
                n_exact += 1
                assert o.caption == captions[key].strip()
                assert o.asset_id == key
            elif "_part_" in key:
                n_part += 1
                base = key.split("_part_")[0]
                assert o.caption == captions[base].strip() and o.asset_id == base
                assert o.extra["caption_source"] == "part_base"
            else:
                n_missing += 1
                assert o.caption == "" and o.short_caption == ""
            if o.caption:
                assert o.short_caption and len(o.short_caption) <= len(o.caption)
                assert o.caption.startswith(o.short_caption.split(",")[0])
    assert n_part > 0, "104348463_171513588 has _part_N shelves"
    assert summary.captions == {"exact": n_exact, "part_base": n_part, "missing": n_missing}


def test_no_part_captions_leaves_parts_empty(tmp_path: Path) -> None:
    s = import_hssd_mini(SCENES, CAPTIONS, tmp_path / "m", text_encoder="hashing:8", scene_ids=[HOUSES[1]],
                         part_captions=False)
    assert s.captions["part_base"] == 0 and s.captions["missing"] > 0


def test_sizes_follow_the_shared_rules(memory: tuple[Path, Any]) -> None:
    scenes = _objects(memory)
    for house in HOUSES:
        by_id = {o.object_id: o for o in scenes[house].objects}
        for det in _detections(house):
            if is_structure(det):
                continue
            o = by_id[det["id"]]
            sx, sy, sz = det["size_xyz"]
            want = size_labels((sx, sy, sz))
            assert {a: o.labels[a] for a in FAMILIES["size"]} == want
            assert sum(o.labels[a] for a in ("size_small", "size_medium", "size_large")) == 1
            assert o.size == pytest.approx(tuple(det["size_xyz"]))
            assert o.center == pytest.approx(tuple(det["center_xyz"]))


def test_categories_complete_and_oov_product_labels(memory: tuple[Path, Any]) -> None:
    scenes = _objects(memory)
    for sc in scenes.values():
        for o in sc.objects:
            assert all(a in o.labels for a in FAMILIES["fine_category"] + FAMILIES["super_category"])
            assert sum(o.labels[a] for a in FAMILIES["fine_category"]) <= 1
    chairs = [o for sc in scenes.values() for o in sc.objects if o.category == "chair"]
    assert chairs and all(o.labels["cat_chair"] and o.labels["super_seating_furniture"] for o in chairs)
    oov = [o for sc in scenes.values() for o in sc.objects if o.category == "drinkware"]
    assert oov and not any(o.labels[a] for o in oov for a in FAMILIES["fine_category"])


def test_materials_three_valued_from_real_product_names(memory: tuple[Path, Any]) -> None:
    objs = {o.extra.get("product_name"): o for sc in _objects(memory).values() for o in sc.objects}
    mats = FAMILIES["material"]
    wood = objs["Cuba Outdoor Lounge Chair, Walnut/Black"]  # walnut -> wood; every other material negative
    assert wood.labels["mat_wood"] is True and not any(wood.labels[m] for m in mats if m != "mat_wood")
    both = objs["Metal And Wood Industrial Coffee Table"]
    assert both.labels["mat_metal"] and both.labels["mat_wood"] and not both.labels["mat_fabric"]
    glass = objs["Flat Glass Pendant Light"]  # names a material outside the vocabulary: all seven negative
    assert all(glass.labels[m] is False for m in mats)
    unknown = objs["Bamboo Plant"] if "Bamboo Plant" in objs else objs["plant"]
    assert not any(m in unknown.labels for m in mats)  # names no material: unknown, not negative


def test_no_labels_from_captions(captions: dict[str, str]) -> None:
    det = next(d for d in _detections(HOUSES[0]) if d["label"] == "chair" and len(d.get("labels", [])) > 1)
    key = asset_key(det["id"])
    plain, _ = object_from_detection(det, {})
    loaded, _ = object_from_detection(det, {key: "A leather, wooden and metal chair with ceramic feet and a mirror."})
    assert loaded.caption.startswith("A leather") and plain.caption == ""
    assert loaded.labels == plain.labels
    # and on the real captions: a caption that says "wood" gives no mat_wood when the product name is silent
    for house in HOUSES:
        for d in _detections(house):
            if is_structure(d) or len(d.get("labels", [])) > 1:
                continue
            o, _ = object_from_detection(d, captions)
            assert not any(m in o.labels for m in FAMILIES["material"])


def test_text_array(memory: tuple[Path, Any]) -> None:
    for sc in _objects(memory).values():
        t = sc.array("text")
        assert t.shape == (sc.n_objects, 64) and t.dtype == np.float32 and np.isfinite(t).all()
        norms = np.linalg.norm(t, axis=1)
        has = np.array([bool(o.caption) for o in sc.objects])
        assert np.allclose(norms[has], 1.0, atol=1e-5)
        assert "visual" not in sc.arrays


def test_summary_figures(memory: tuple[Path, Any]) -> None:
    s = memory[1]
    d = s.to_dict()
    assert d["objects"] == sum(s.objects_per_house.values())
    assert d["labelled_share"]["fine_category"] == 1.0 and d["labelled_share"]["size"] == 1.0
    assert 0.0 < d["labelled_share"]["material"] < 0.5 and d["labelled_share"]["roughness"] == 0.0
    assert "articulatable" in d["too_few_positives"]
    assert all(s.positives[a] < 30 for a in d["too_few_positives"])
    assert "Captions:" in s.render() and "Labelled share per family" in s.render()


def test_cli_import_refuses_non_empty_out_unless_force(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "mem"
    args = ["import", "hssd-mini", "--scenes", str(SCENES), "--captions", str(CAPTIONS), "--out", str(out),
            "--text-encoder", "hashing:16"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "Imported 10 houses" in r.output and "Captions:" in r.output and "fewer than 30 positives" in r.output
    r = runner.invoke(app, args)
    assert r.exit_code != 0 and "already holds a memory" in r.output and "--force" in r.output and "--append" not in r.output
    r = runner.invoke(app, [*args, "--force", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output.strip().splitlines()[-1])
    assert doc["houses"] == 10 and doc["objects"] == sum(doc["objects_per_house"].values())
    assert open_reader(out).scene_ids()
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    r = runner.invoke(app, [*args[:-4], "--out", str(other), "--force"])
    assert r.exit_code != 0 and "not a memory root" in r.output
    assert (other / "notes.txt").read_text() == "keep me"

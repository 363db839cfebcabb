"""Importers of other people's formats: Hydra / Spark-DSG JSON (the real apartment export of ../shared/data),
ConceptGraphs' obj_json export, HSSD-hab dataset folders (built here with generated GLB assets), and the GLB reader.

Every import goes through the command line (typer's CliRunner) into a memory that is then read back, so what is
checked is what a user gets: objects, boxes, labels, rooms, edges, captions and the summary's warnings.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests._import_fixtures import HAB_ASSETS, HAB_CAPTIONS, build_hssd_hab, edit_glb_json, write_cg_json
from tests.shared_data import SHARED_DATA
from typer.testing import CliRunner

from frame_retrieval.cli.main import app
from frame_retrieval.importers.glb import GlbError, read_glb, write_glb
from frame_retrieval.importers.spark_dsg import load_label_map, node_symbol
from frame_retrieval.memory.db import open_reader
from frame_retrieval.memory.model import Scene

ENC = "hashing:64"
DSG = SHARED_DATA / "spark-dsg" / "apartment_dsg.json"
needs_dsg = pytest.mark.skipif(not DSG.is_file(), reason=f"{DSG} not available")


def _run(args: list[str]) -> Any:
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return r


def _scene(memory: Path, scene_id: str) -> Scene:
    with open_reader(memory) as store:
        assert store.scene_ids() == [scene_id]
        return store.load(scene_id)


# ---------------------------------------------------------------------------------------------- Spark-DSG
def _dsg_objects() -> list[dict[str, Any]]:
    doc = json.loads(DSG.read_text())
    return [n for n in doc["nodes"] if n["attributes"].get("type") == "ObjectNodeAttributes"]


@needs_dsg
def test_spark_dsg_real_file_with_a_label_map(tmp_path: Path) -> None:
    labels = tmp_path / "labels.json"
    labels.write_text(json.dumps({"5": "chair", "11": "ceiling lamp"}))  # 16 left out on purpose
    r = _run(["import", "spark-dsg", "--file", str(DSG), "--labels", str(labels), "--out", str(tmp_path / "m"),
              "--text-encoder", ENC, "--json"])
    rep = json.loads(r.output)
    scene = _scene(tmp_path / "m", "apartment_dsg")
    truth = _dsg_objects()
    assert scene.n_objects == len(truth) == 7
    by_id = {o.object_id: o for o in scene.objects}
    for node in truth:
        o = by_id[node_symbol(node["id"])]
        bb = node["attributes"]["bounding_box"]
        assert o.size == pytest.approx([hi - lo for lo, hi in zip(bb["min"], bb["max"], strict=True)])
        assert o.center == pytest.approx([(hi + lo) / 2 for lo, hi in zip(bb["min"], bb["max"], strict=True)])
        assert o.extra["semantic_label"] == node["attributes"]["semantic_label"]
        assert o.caption == ""
    cats = {o.extra["semantic_label"]: o.category for o in scene.objects}
    assert cats == {5: "chair", 11: "ceiling lamp", 16: "unknown"}
    chair = next(o for o in scene.objects if o.category == "chair")
    assert chair.labels["cat_chair"] is True and chair.labels["super_seating_furniture"] is True
    assert chair.short_caption == "chair"
    unknown = [o for o in scene.objects if o.category == "unknown"]
    assert len(unknown) == 2
    for o in unknown:  # no category labels at all (unknown, not false), sizes still known
        assert not any(a.startswith(("cat_", "super_")) for a in o.labels)
        assert "size_small" in o.labels
    # one room layer node; objects reach it through their places
    assert [r.room_id for r in scene.rooms] == ["R0"]
    assert {o.room for o in scene.objects} <= {"R0", None}
    assert sum(o.room == "R0" for o in scene.objects) == 3
    assert scene.edges == []  # the apartment has no object-object edges
    assert scene.arrays["text"].shape == (7, 64)
    notes = " ".join(rep["notes"])
    assert "16 x2" in notes and "no captions" in notes
    assert rep["missing"]["label-map entry"] == 2


@needs_dsg
def test_spark_dsg_without_a_label_map_says_what_is_missing(tmp_path: Path) -> None:
    r = _run(["import", "spark-dsg", "--file", str(DSG), "--out", str(tmp_path / "m"), "--text-encoder", ENC])
    assert "no label map (--labels)" in r.output
    scene = _scene(tmp_path / "m", "apartment_dsg")
    assert {o.category for o in scene.objects} == {"unknown"}
    assert "text" not in scene.arrays  # nothing to encode
    assert all(set(o.labels) == {a for a in o.labels if a.startswith("size_")} for o in scene.objects)


def test_label_map_formats_agree(tmp_path: Path) -> None:
    want = {5: "chair", 11: "ceiling lamp"}
    (tmp_path / "a.json").write_text('{"5": "chair", "11": "ceiling lamp"}')
    (tmp_path / "b.json").write_text('[{"label": 5, "name": "chair"}, {"label": 11, "name": "ceiling lamp"}]')
    (tmp_path / "c.csv").write_text("label,name\n5,chair\n11,ceiling lamp\n")
    (tmp_path / "d.csv").write_text("5,chair\n11,ceiling lamp\n")
    (tmp_path / "e.yaml").write_text("---\ntotal_semantic_labels: 20\nobject_labels: [5, 11]\nlabel_names:\n"
                                     "  - {label: 5, name: chair}\n  - {label: 11, name: ceiling lamp}\n")
    for name in ("a.json", "b.json", "c.csv", "d.csv", "e.yaml"):
        if name.endswith(".yaml"):
            pytest.importorskip("yaml")
        assert load_label_map(tmp_path / name) == want, name


def test_spark_dsg_synthetic_graph_edges_and_oriented_boxes(tmp_path: Path) -> None:
    """The newer box form (dimensions + world_P_center + rotation) and object-object edges."""
    o = lambda i: (ord("O") << 56) | i  # noqa: E731
    p = (ord("p") << 56) | 1
    room = (ord("R") << 56) | 2
    half = math.sqrt(0.5)
    doc = {"nodes": [
        {"id": o(0), "layer": [2, 0], "attributes": {"type": "ObjectNodeAttributes", "semantic_label": 1,
                                                      "bounding_box": {"type": "OBB", "dimensions": [2.0, 1.0, 0.5],
                                                                       "world_P_center": [0, 0, 0.25],
                                                                       "world_R_center": {"w": half, "x": 0, "y": 0,
                                                                                          "z": half}}}},
        {"id": o(1), "layer": 2, "attributes": {"type": "ObjectNodeAttributes", "semantic_label": 2,
                                                "bounding_box": {"min": [1, 1, 0], "max": [1.5, 1.5, 1]}}},
        {"id": p, "layer": 3, "attributes": {"type": "PlaceNodeAttributes"}},
        {"id": room, "layer": 4, "attributes": {"type": "RoomNodeAttributes"}},
    ], "edges": [{"source": o(0), "target": o(1)}, {"source": p, "target": o(1)}, {"source": room, "target": p}]}
    f = tmp_path / "g.json"
    f.write_text(json.dumps(doc))
    (tmp_path / "l.json").write_text('{"1": "sofa", "2": "table"}')
    _run(["import", "spark-dsg", "--file", str(f), "--labels", str(tmp_path / "l.json"), "--scene-id", "flat",
          "--out", str(tmp_path / "m"), "--text-encoder", ENC])
    scene = _scene(tmp_path / "m", "flat")
    sofa, table = scene.objects
    assert sofa.size == pytest.approx((1.0, 2.0, 0.5))  # rotated 90 degrees about z
    assert [(e.subject, e.relation, e.object) for e in scene.edges] == [("O0", "connected", "O1")]
    assert (sofa.room, table.room) == (None, "R2")


def test_spark_dsg_box_with_an_out_of_range_rotation_is_skipped_and_counted(tmp_path: Path) -> None:
    """A world_R_center component beyond the float range (10**400) makes that object's box unusable, like a
    non-finite min/max: the object is skipped with the reason in the summary, the other objects import."""
    o = lambda i: (ord("O") << 56) | i  # noqa: E731
    box = {"dimensions": [2.0, 1.0, 0.5], "world_P_center": [0, 0, 0.25], "world_R_center": {"w": 10**400, "x": 0,
                                                                                              "y": 0, "z": 0}}
    doc = {"nodes": [
        {"id": o(0), "layer": 2, "attributes": {"type": "ObjectNodeAttributes", "semantic_label": 1,
                                                "bounding_box": box}},
        {"id": o(1), "layer": 2, "attributes": {"type": "ObjectNodeAttributes", "semantic_label": 1,
                                                "bounding_box": {"min": [1, 1, 0], "max": [1.5, 1.5, 1]}}},
    ], "edges": []}
    f = tmp_path / "g.json"
    f.write_text(json.dumps(doc))
    r = _run(["import", "spark-dsg", "--file", str(f), "--out", str(tmp_path / "m"), "--text-encoder", ENC, "--json"])
    rep = json.loads(r.output)
    assert _scene(tmp_path / "m", "g").object_ids == ["O1"]
    (reason, n), = rep["skipped"].items()
    assert n == 1 and "world_R_center" in reason and "out-of-range" in reason
    assert "quaternion w, x, y, z of finite numbers" in reason


# ---------------------------------------------------------------------------------------------- ConceptGraphs JSON
def test_conceptgraphs_obj_json_with_sibling_edges(tmp_path: Path) -> None:
    f = write_cg_json(tmp_path / "exp")
    r = _run(["import", "conceptgraphs", "--file", str(f), "--out", str(tmp_path / "m"), "--text-encoder", ENC,
              "--json"])
    rep = json.loads(r.output)
    scene = _scene(tmp_path / "m", "obj_json_r_mapping")
    assert scene.object_ids == ["object_1", "object_2", "object_3"]
    chair, _table, lamp = scene.objects
    assert chair.category == "armchair" and chair.labels["cat_chair"] is True
    assert chair.center == (1.0, 2.0, 0.48) and chair.size == (0.8, 0.85, 0.95)
    assert chair.caption.startswith("A grey fabric armchair") and chair.short_caption == "armchair"
    assert "mat_fabric" not in chair.labels  # never from captions
    assert lamp.caption == "" and rep["missing"] == {"object_caption": 1}
    assert chair.extra["conceptgraphs_id"] == 3 and chair.extra["bbox_volume"] == pytest.approx(0.65)
    assert [(e.subject, e.relation, e.object) for e in scene.edges] == [
        ("object_3", "on top of", "object_2"), ("object_2", "next to", "object_1")]
    assert any("sibling file edge_json_r_mapping.json" in n for n in rep["notes"])
    assert scene.arrays["text"].shape == (3, 64)


def test_conceptgraphs_obj_json_options(tmp_path: Path) -> None:
    f = write_cg_json(tmp_path / "exp", edges=False)
    r = _run(["import", "conceptgraphs", "--file", str(f), "--scene-id", "room0", "--up-axis", "y",
              "--out", str(tmp_path / "m"), "--text-encoder", ENC])
    assert "no edges imported" in r.output
    scene = _scene(tmp_path / "m", "room0")
    chair = scene.objects[0]
    assert chair.center == pytest.approx((1.0, -0.48, 2.0)) and chair.size == pytest.approx((0.8, 0.95, 0.85))
    assert scene.edges == []


# ---------------------------------------------------------------------------------------------- GLB + HSSD-hab
def test_glb_reader_bounds_materials_and_node_transforms(tmp_path: Path) -> None:
    mats = [{"name": "Wood", "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.8}},
            {"name": "Steel"}]  # no factors: glTF's defaults (1.0) apply
    nodes = [{"children": [1], "translation": [0, 1, 0], "scale": [2, 1, 1]}, {"mesh": 0}, {"mesh": 1}]
    f = write_glb(tmp_path / "a.glb", [([0, 0, 0], [1, 1, 1], 0), ([5, 0, 0], [6, 0.5, 1], 1)], mats, nodes)
    info = read_glb(f)
    assert info.bounds_min == pytest.approx((0, 0, 0)) and info.bounds_max == pytest.approx((6, 2, 1))
    assert [(m.name, m.metallic, m.roughness, m.weight) for m in info.materials] == [
        ("Wood", 0.0, 0.8, 8.0), ("Steel", 1.0, 1.0, 8.0)]
    # without min/max the vertices are read from the binary chunk: same bounds
    g = write_glb(tmp_path / "b.glb", [([-1, 0, -2], [1, 3, 2], 0)], mats[:1], with_min_max=False)
    assert read_glb(g).extent == pytest.approx((2, 3, 4))
    bad = tmp_path / "c.glb"
    bad.write_bytes(f.read_bytes()[:40])
    with pytest.raises(GlbError, match="truncated"):
        read_glb(bad)


#: A malformed glTF field -> (min/max on the POSITION accessors?, where, value, words the GlbError must hold).
GLB_BAD_FIELDS: dict[str, tuple[bool, list[Any], Any, list[str]]] = {
    "scene nodes not a list": (True, ["scenes", 0, "nodes"], 5,
                               ["scenes[0].nodes must be a list of root node indices", "got 5"]),
    "node children not a list": (True, ["nodes", 0, "children"], 2.5,
                                 ["nodes[0].children must be a list of child node indices", "got 2.5"]),
    "primitives not a list": (True, ["meshes", 0, "primitives"], -1, ["meshes[0].primitives must be a list", "got -1"]),
    "attributes not an object": (True, ["meshes", 0, "primitives", 0, "attributes"], [1, 2, 3],
                                 ["meshes[0].primitives[0].attributes must be a JSON object", '{"POSITION": 0}',
                                  "got [1, 2, 3]"]),
    "attributes a string": (True, ["meshes", 0, "primitives", 0, "attributes"], "x",
                            ["primitives[0].attributes must be a JSON object", "got 'x'"]),
    "count a list": (True, ["accessors", 0, "count"], [1, 2, 3],
                     ["POSITION accessor's count (its number of vertices) must be a 64-bit integer", "got [1, 2, 3]"]),
    "count a string": (True, ["accessors", 0, "count"], "x", ["accessor's count", "must be a 64-bit integer", "'x'"]),
    "count beyond 64 bits": (True, ["accessors", 0, "count"], 10**400, ["accessor's count", "a 401-digit integer"]),
    "count null, no min/max": (False, ["accessors", 0, "count"], None, ["accessor's count", "integer >= 0", "None"]),
    "count negative, no min/max": (False, ["accessors", 0, "count"], -1, ["accessor's count", "integer >= 0", "got -1"]),
    "bufferViews not a list": (False, ["bufferViews"], 5, ["bufferViews must be a list of buffer views", "got 5"]),
    "bufferViews a string": (False, ["bufferViews"], "x", ["bufferViews must be a list", "got 'x'"]),
    "buffer view not an object": (False, ["bufferViews", 0], None, ["bufferViews[0] must be a JSON object", "got None"]),
    "byteOffset not a number": (False, ["bufferViews", 0, "byteOffset"], [],
                                ["bufferViews[0].byteOffset must be a 64-bit integer", "got []"]),
    "byteStride a string": (False, ["bufferViews", 0, "byteStride"], "x", ["bufferViews[0].byteStride", "got 'x'"]),
}


def _set_in(doc: Any, where: list[Any], value: Any) -> None:
    for k in where[:-1]:
        doc = doc[k]
    doc[where[-1]] = value


@pytest.mark.parametrize("case", list(GLB_BAD_FIELDS))
def test_glb_reader_refuses_malformed_fields_by_name(tmp_path: Path, case: str) -> None:
    """A field of the wrong type is a GlbError naming the field, what it must be and the fix (no TypeError)."""
    with_min_max, where, value, words = GLB_BAD_FIELDS[case]
    nodes = [{"mesh": 0, "children": [1]}, {"mesh": 0, "translation": [0, 1, 0]}]
    f = write_glb(tmp_path / "a.glb", [([0, 0, 0], [1, 1, 1], 0)], [{"name": "Wood"}], nodes, with_min_max)
    assert read_glb(f).n_primitives == 2
    edit_glb_json(f, lambda gltf: _set_in(gltf, where, value))
    with pytest.raises(GlbError) as exc:
        read_glb(f)
    msg = str(exc.value)
    assert msg.startswith(f"{f}: ") and "Fix: re-export the asset" in msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def test_glb_reader_takes_integers_beyond_float_range_as_non_finite(tmp_path: Path) -> None:
    """A min/max entry or a PBR factor of 10**400 is treated like a non-finite one (no OverflowError): the bounds
    come from the vertices, the factor is unknown."""
    mats = [{"name": "Wood", "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.8}}]
    f = write_glb(tmp_path / "a.glb", [([-1, 0, -2], [1, 3, 2], 0)], mats)
    edit_glb_json(f, lambda gltf: (_set_in(gltf, ["accessors", 0, "min", 0], 10**400),
                                   _set_in(gltf, ["materials", 0, "pbrMetallicRoughness", "roughnessFactor"], 10**400)))
    info = read_glb(f)
    assert info.bounds_min == pytest.approx((-1, 0, -2)) and info.bounds_max == pytest.approx((1, 3, 2))
    assert [(m.name, m.metallic, m.roughness) for m in info.materials] == [("Wood", 0.0, None)]


def test_hssd_hab_region_without_heights_holds_the_objects_inside_its_floor_polygon(tmp_path: Path) -> None:
    """A region with neither floor_height nor extrusion_height bounds nothing vertically (its top was -inf + inf =
    NaN before, so it held no object)."""
    ds = build_hssd_hab(tmp_path / "hab")
    cfg = ds / "semantics" / "scenes" / "house_a.semantic_config.json"
    doc = json.loads(cfg.read_text())
    for region in doc["region_annotations"]:
        region.pop("floor_height"), region.pop("extrusion_height")
    cfg.write_text(json.dumps(doc))
    _run(["import", "hssd-hab", "--dataset", str(ds), "--out", str(tmp_path / "m"), "--text-encoder", ENC])
    scene = _scene(tmp_path / "m", "house_a")
    assert [o.room for o in scene.objects] == ["region_0", None, "region_0", "region_0"]  # as with heights


def test_hssd_hab_dataset_with_generated_glbs(tmp_path: Path) -> None:
    ds = build_hssd_hab(tmp_path / "hab")
    caps = tmp_path / "caps.json"
    caps.write_text(json.dumps(HAB_CAPTIONS))
    r = _run(["import", "hssd-hab", "--dataset", str(ds), "--captions", str(caps), "--out", str(tmp_path / "m"),
              "--text-encoder", ENC, "--json"])
    rep = json.loads(r.output)
    scene = _scene(tmp_path / "m", "house_a")
    t1, t2, t3 = list(HAB_ASSETS)
    assert scene.object_ids == [f"{t1}@0", f"{t1}@1", f"{t2}@2", f"{t3}@3"]
    table, turned, lamp, cabinet = scene.objects
    # Habitat (x, y up, z) -> stored (x, -z, y); the table stands on the floor at translation (1, 0, -2)
    assert table.center == pytest.approx((1.0, 2.0, 0.375)) and table.size == pytest.approx((1.2, 0.8, 0.75))
    assert turned.size == pytest.approx((0.8, 1.2, 0.75))  # yawed 90 degrees: the box turns
    assert turned.labels == table.labels  # sizes from the asset's own upright extent, not the turned box
    assert lamp.size == pytest.approx((0.3, 0.3, 1.7 * 1.2))  # non-uniform scale
    assert table.asset_id == turned.asset_id == t1
    assert table.category == "table" and table.labels["cat_table"] and table.labels["super_support_furniture"]
    assert table.labels["mat_wood"] is True and table.labels["mat_metal"] is False
    assert table.labels["roughness_matte"] is True and table.labels["metallic"] is False
    assert lamp.labels["mat_metal"] and lamp.labels["metallic"] and lamp.labels["roughness_glossy"]
    assert lamp.labels["size_tall"] is True
    assert cabinet.labels["articulatable"] is True and table.labels["articulatable"] is False
    assert "metallic" not in cabinet.labels and "roughness_matte" not in cabinet.labels  # textured PBR: unknown
    assert cabinet.labels["mat_fabric"] is True
    assert table.caption == HAB_CAPTIONS[t1] and cabinet.caption == ""
    assert table.extra["product_name"] == "Oak Dining Table" and table.extra["materials"] == ["Wood_Oak"]
    assert [(r.room_id, r.room_type) for r in scene.rooms] == [("region_0", "living_room")]
    assert [o.room for o in scene.objects] == ["region_0", None, "region_0", "region_0"]
    assert scene.edges == []
    assert rep["skipped"] == {"articulated object instance (URDF, not read)": 1}
    assert rep["missing"] == {"caption": 1}
    assert scene.arrays["text"].shape == (4, 64)


def test_hssd_hab_with_real_hssd_hashes_and_captions(tmp_path: Path) -> None:
    """Real HSSD asset hashes and their real captions (hssd-mini's asset_captions.json) go through the importer."""
    caps_file = SHARED_DATA / "hssd-mini" / "asset_captions.json"
    scene_file = SHARED_DATA / "hssd-mini" / "scenes" / "102344193.json"
    if not caps_file.is_file() or not scene_file.is_file():
        pytest.skip("hssd-mini not available")
    captions = json.loads(caps_file.read_text())
    dets = [d for d in json.loads(scene_file.read_text())["detections"]
            if d["id"].split("@")[0] in captions and d.get("labels")][:3]
    root = tmp_path / "hab"
    rows, insts = ["id,main_category,super_category,isArticulatable"], []
    for d in dets:
        h = d["id"].split("@")[0]
        sx, sy, sz = d["size_xyz"]  # z up -> the asset's y up frame: (x, z, y)
        write_glb(root / "objects" / h[0] / f"{h}.glb", [([-sx / 2, 0, -sy / 2], [sx / 2, sz, sy / 2], 0)],
                  [{"name": "Default"}])
        (root / "objects" / h[0] / f"{h}.object_config.json").write_text(json.dumps({"render_asset": f"{h}.glb"}))
        rows.append(f"{h},{d['label']},,")
        cx, cy, cz = d["center_xyz"]
        insts.append({"template_name": h, "translation": [cx, cz - sz / 2, -cy], "rotation": [1, 0, 0, 0]})
    (root / "semantics").mkdir(parents=True)
    (root / "semantics" / "objects.csv").write_text("\n".join(rows) + "\n")
    (root / "scenes").mkdir()
    (root / "scenes" / "102344193.scene_instance.json").write_text(json.dumps({"object_instances": insts}))
    _run(["import", "hssd-hab", "--dataset", str(root), "--captions", str(caps_file), "--out", str(tmp_path / "m"),
          "--text-encoder", ENC])
    scene = _scene(tmp_path / "m", "102344193")
    assert len(scene.objects) == len(dets) == 3
    for o, d in zip(scene.objects, dets, strict=True):
        assert o.caption == captions[d["id"].split("@")[0]].strip()
        assert o.category == d["label"]
        assert np.allclose(o.center, d["center_xyz"], atol=1e-5) and np.allclose(o.size, d["size_xyz"], atol=1e-5)


# ---------------------------------------------------------------------------------------------- shared options
def _json_scenes(folder: Path) -> Path:
    f = folder / "scenes.json"
    obj = {"category": "chair", "center": [0, 0, 0.5], "size": [0.5, 0.5, 1.0]}
    f.write_text(json.dumps({"scenes": [{"scene_id": "s", "objects": [{"object_id": "a", **obj},
                                                                       {"object_id": "b", **obj}]}]}))
    return f


def _tiny_dsg(folder: Path) -> Path:
    f = folder / "g.json"
    box = {"min": [0, 0, 0], "max": [1, 1, 1]}
    nodes = [{"id": (ord("O") << 56) | i, "layer": 2,
              "attributes": {"type": "ObjectNodeAttributes", "semantic_label": 1, "bounding_box": box}}
             for i in range(2)]
    f.write_text(json.dumps({"nodes": nodes, "edges": []}))
    return f


#: command, its input arguments (given a folder), the refusal of --max-elements 1, its limit options in help order
SHARED = {
    "json": (lambda d: ["--file", str(_json_scenes(d))], "lists too many objects",
             ["--max-input-bytes", "--max-json-depth", "--max-elements"]),
    "conceptgraphs": (lambda d: ["--file", str(write_cg_json(d / "exp"))], "too many objects in one scene",
                      ["--max-input-bytes", "--max-elements", "--max-array-bytes"]),
    "spark-dsg": (lambda d: ["--file", str(_tiny_dsg(d))], "too many nodes and edges",
                  ["--max-input-bytes", "--max-json-depth", "--max-elements"]),
    "hssd-hab": (lambda d: ["--dataset", str(build_hssd_hab(d / "hab"))], "too many object instances",
                 ["--max-input-bytes", "--max-json-depth", "--max-elements"]),
}


@pytest.mark.parametrize("cmd", list(SHARED))
def test_import_commands_share_the_writing_options(tmp_path: Path, cmd: str) -> None:
    """--force, --append, --json and the limits come after each command's own options and reach the import."""
    inputs, refusal, limit_opts = SHARED[cmd]
    r = CliRunner().invoke(app, ["import", cmd, "--help"], terminal_width=200)
    assert r.exit_code == 0, r.output
    shown = [line.split()[0] for line in r.output.splitlines() if line.strip().startswith("--")]
    assert shown[-len(limit_opts) - 4:] == ["--force", "--append", "--json", *limit_opts, "--help"]
    args = ["import", cmd, *inputs(tmp_path), "--out", str(tmp_path / "m"), "--text-encoder", ENC]
    r = CliRunner().invoke(app, [*args, "--max-elements", "1"])
    assert r.exit_code == 2 and refusal in r.output and "over the limit of 1" in r.output, r.output
    r = CliRunner().invoke(app, [*args, "--max-elements", "0"])
    assert r.exit_code == 2 and "--max-elements (or FRAME_MAX_ELEMENTS) must be a positive integer" in r.output
    rep = json.loads(_run([*args, "--json"]).output)
    assert rep["objects"] >= 2
    r = CliRunner().invoke(app, [*args, "--append"])
    assert r.exit_code == 2 and "already holds scene(s)" in r.output, r.output
    assert json.loads(_run([*args, "--append", "--force", "--json"]).output)["objects"] == rep["objects"]

"""Small input files in other people's formats, built by the tests: an HSSD-hab dataset folder with generated GLBs,
and a ConceptGraphs obj_json / edge_json pair (the shapes follow the public exporters; see docs/importers.md)."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

from frame_retrieval.importers.glb import CHUNK_JSON, GLB_MAGIC, write_glb

#: Three assets: (template, GLB boxes (lo, hi, material index) in the asset's frame, y up, materials).
HAB_ASSETS: dict[str, tuple[list[tuple[list[float], list[float], int]], list[dict[str, Any]]]] = {
    # a wooden table, 1.2 x 0.75 (high) x 0.8, two parts: top (oak, matte) and legs (oak)
    "aaaa000000000000000000000000000000000001": (
        [([-0.6, 0.70, -0.4], [0.6, 0.75, 0.4], 0), ([-0.55, 0.0, -0.35], [0.55, 0.70, 0.35], 0)],
        [{"name": "Wood_Oak", "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.9}}],
    ),
    # a tall metal floor lamp, 0.3 x 1.7 x 0.3: glossy metal, fully metallic
    "bbbb000000000000000000000000000000000002": (
        [([-0.15, 0.0, -0.15], [0.15, 1.7, 0.15], 0)],
        [{"name": "Metal_Chrome", "pbrMetallicRoughness": {"metallicFactor": 1.0, "roughnessFactor": 0.2,
                                                            "baseColorFactor": [0.8, 0.8, 0.8, 1.0]}}],
    ),
    # a cabinet 0.8 x 0.9 x 0.4 with a textured (unknown-PBR) fabric part
    "cccc000000000000000000000000000000000003": (
        [([-0.4, 0.0, -0.2], [0.4, 0.9, 0.2], 0)],
        [{"name": "fabric_grey", "pbrMetallicRoughness": {"metallicRoughnessTexture": {"index": 0}}}],
    ),
}

HAB_SEMANTICS = (
    "id,name,main_category,super_category,isArticulatable\n"
    "aaaa000000000000000000000000000000000001,Oak Dining Table,table,support_furniture,False\n"
    "bbbb000000000000000000000000000000000002,Chrome Floor Lamp,floor_lamp,lighting,False\n"
    "cccc000000000000000000000000000000000003,Grey Cabinet,cabinet,storage_furniture,True\n"
)

#: 90 degrees about +y, as Habitat writes a rotation: [w, x, y, z].
YAW_90 = [0.7071067811865476, 0.0, 0.7071067811865476, 0.0]


def build_hssd_hab(root: Path, *, extra_instances: list[dict[str, Any]] | None = None) -> Path:
    """An HSSD-hab-shaped dataset under ``root``: 3 assets, one scene ``house_a`` with 4 instances and a region."""
    for template, (boxes, mats) in HAB_ASSETS.items():
        d = root / "objects" / template[0]
        write_glb(d / f"{template}.glb", boxes, mats)
        (d / f"{template}.object_config.json").write_text(json.dumps(
            {"render_asset": f"{template}.glb", "up": [0, 1, 0], "front": [0, 0, -1]}))
    (root / "semantics").mkdir(parents=True, exist_ok=True)
    (root / "semantics" / "objects.csv").write_text(HAB_SEMANTICS)
    t1, t2, t3 = list(HAB_ASSETS)
    instances: list[dict[str, Any]] = [
        {"template_name": t1, "translation": [1.0, 0.0, -2.0], "rotation": [1, 0, 0, 0], "motion_type": "STATIC"},
        {"template_name": t1, "translation": [4.0, 0.0, -2.0], "rotation": YAW_90},
        {"template_name": t2, "translation": [2.0, 0.0, -3.0], "rotation": [1, 0, 0, 0], "non_uniform_scale": [1, 1.2, 1]},
        {"template_name": t3, "translation": [0.5, 0.0, -0.5], "rotation": [1, 0, 0, 0]},
        *(extra_instances or []),
    ]
    (root / "scenes").mkdir(parents=True, exist_ok=True)
    (root / "scenes" / "house_a.scene_instance.json").write_text(json.dumps(
        {"stage_instance": {"template_name": "stages/house_a"}, "object_instances": instances,
         "articulated_object_instances": [{"template_name": "fridge", "translation": [0, 0, 0]}]}))
    (root / "semantics" / "scenes").mkdir(parents=True, exist_ok=True)
    (root / "semantics" / "scenes" / "house_a.semantic_config.json").write_text(json.dumps(
        {"region_annotations": [{"name": "living room", "label": "living_room", "floor_height": 0.0,
                                 "extrusion_height": 3.0,
                                 "poly_loop": [[0, 0, 0], [3, 0, 0], [3, 0, -4], [0, 0, -4]]}]}))
    return root


HAB_CAPTIONS = {
    "aaaa000000000000000000000000000000000001": "An oak dining table with four straight legs.",
    "bbbb000000000000000000000000000000000002": "A tall chrome floor lamp, with a slim pole and round base.",
}


def cg_objects() -> dict[str, Any]:
    """An ``obj_json`` export as ConceptGraphs' ``save_obj_json`` writes it (ids are ``curr_obj_num``)."""
    return {
        "object_1": {"id": 3, "object_tag": "armchair", "object_caption": "A grey fabric armchair with wooden legs.",
                     "bbox_extent": [0.8, 0.85, 0.95], "bbox_center": [1.0, 2.0, 0.48], "bbox_volume": 0.65},
        "object_2": {"id": 7, "object_tag": "side table", "object_caption": "A small round wooden side table.",
                     "bbox_extent": [0.5, 0.5, 0.55], "bbox_center": [1.9, 2.1, 0.28], "bbox_volume": 0.14},
        "object_3": {"id": 9, "object_tag": "lamp", "object_caption": None,
                     "bbox_extent": [0.3, 0.3, 0.5], "bbox_center": [1.9, 2.1, 0.8], "bbox_volume": 0.05},
    }


def cg_edges() -> dict[str, Any]:
    """The matching ``edge_json`` export (``save_edge_json``)."""
    return {
        "edge_0": {"edge_id": 0, "edge_description": "lamp on top of side table", "num_detections": 1,
                   "object_1_id": 9, "object_1_tag": "lamp", "object_2_id": 7, "object_2_tag": "side table",
                   "relationship": "on top of"},
        "edge_1": {"edge_id": 1, "edge_description": "side table next to armchair", "num_detections": 1,
                   "object_1_id": 7, "object_1_tag": "side table", "object_2_id": 3, "object_2_tag": "armchair",
                   "relationship": "next to"},
    }


def write_cg_json(folder: Path, suffix: str = "r_mapping", edges: bool = True) -> Path:
    """``obj_json_<suffix>.json`` (and ``edge_json_<suffix>.json``) in ``folder``; returns the object file."""
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / f"obj_json_{suffix}.json"
    p.write_text(json.dumps(cg_objects(), indent=2))
    if edges:
        (folder / f"edge_json_{suffix}.json").write_text(json.dumps(cg_edges(), indent=2))
    return p


def edit_glb_json(path: Path, change: Callable[[dict[str, Any]], Any]) -> Path:
    """Rewrite the JSON chunk of the GLB at ``path`` (``change`` edits the glTF document in place), keeping its BIN
    chunk byte for byte; returns ``path``."""
    data = path.read_bytes()
    (json_len,) = struct.unpack_from("<I", data, 12)
    gltf = json.loads(data[20 : 20 + json_len])
    change(gltf)
    js = json.dumps(gltf).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), CHUNK_JSON) + js + data[20 + json_len :]
    path.write_bytes(struct.pack("<III", GLB_MAGIC, 2, 12 + len(body)) + body)
    return path

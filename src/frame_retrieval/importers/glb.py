"""A small, bounded reader of binary glTF 2.0 (``.glb``) files: the asset's bounds and its materials.

Only what the HSSD-hab importer needs, with no dependency beyond numpy: the JSON chunk is parsed (within the
input limits), the default scene's node hierarchy is walked (``matrix`` or ``translation``/``rotation``/``scale``),
and each mesh primitive's ``POSITION`` accessor contributes the 8 corners of its ``min``/``max`` box (which glTF
requires for positions) transformed to the asset frame. When an accessor lacks ``min``/``max``, its float32 vertices
are read from the binary chunk instead. Materials give their ``name`` and ``pbrMetallicRoughness`` factors; a
factor is only reported as the material's value when no ``metallicRoughnessTexture`` modulates it (glTF's default
factors, 1.0, apply when a factor is absent). Each material's weight is the vertex count of the primitives using
it (a proxy for its share of the surface).

Spec: https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html (GLB container: a 12-byte header, a JSON chunk, an
optional BIN chunk).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.importers._common import shown_number
from frame_retrieval.limits import InputLimits, check_json_depth

GLB_MAGIC = 0x46546C67  # b"glTF"
CHUNK_JSON = 0x4E4F534A  # b"JSON"
CHUNK_BIN = 0x004E4942  # b"BIN\0"
FLOAT = 5126


class GlbError(ValueError):
    """A GLB file cannot be read; the message names the file, the problem and the fix."""


@dataclass(frozen=True)
class GlbMaterial:
    """One material of a GLB asset.

    Attributes:
        name: the material's name (``""`` when it has none).
        base_color: ``baseColorFactor`` (RGBA, default 1, 1, 1, 1).
        metallic / roughness: the factors when no texture modulates them, else None (unknown).
        weight: vertices of the primitives that use the material (surface-share proxy).
    """

    name: str
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    metallic: float | None = 1.0
    roughness: float | None = 1.0
    weight: float = 0.0


@dataclass
class GlbInfo:
    """What :func:`read_glb` found.

    Attributes:
        bounds_min / bounds_max: the asset's axis-aligned bounds ``[3]`` in its own frame (glTF: y up, metres).
        materials: the materials used by the mesh primitives, in file order.
        n_primitives: mesh primitives with positions.
    """

    bounds_min: tuple[float, float, float]
    bounds_max: tuple[float, float, float]
    materials: list[GlbMaterial] = field(default_factory=list)
    n_primitives: int = 0

    @property
    def extent(self) -> tuple[float, float, float]:
        """``bounds_max - bounds_min`` (x, y, z) in the asset frame."""
        return (
            self.bounds_max[0] - self.bounds_min[0],
            self.bounds_max[1] - self.bounds_min[1],
            self.bounds_max[2] - self.bounds_min[2],
        )


def _fail(
    path: Path, problem: str, fix: str = "re-export the asset as glTF 2.0 binary (.glb), or replace the file"
) -> GlbError:
    return GlbError(f"{path}: {problem}. Fix: {fix}.")


def _finite(x: int | float) -> bool:
    """``math.isfinite``, False (not OverflowError) for an integer beyond float64 (``10**400``)."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _list(path: Path, d: dict[str, Any], key: str, where: str, what: str) -> list[Any]:
    """``d[key]`` (``[]`` when absent, null or empty); a GlbError naming ``where.key`` when it is something else."""
    v = d.get(key) or []
    if not isinstance(v, list):
        raise _fail(path, f"{f'{where}.' if where else ''}{key} must be a list of {what}, got {_shown(v)}")
    return v


def _int(path: Path, v: Any, what: str, minimum: int | None = None) -> int:
    """``int(v)`` of a glTF integer property; a GlbError naming ``what`` when it is not a number, is beyond 64 bits
    or is below ``minimum``."""
    try:
        n: int | None = int(v)
    except (TypeError, ValueError, OverflowError):
        n = None
    if n is None or not -(2**63) <= n < 2**63 or (minimum is not None and n < minimum):
        at_least = "" if minimum is None else f" >= {minimum}"
        raise _fail(path, f"{what} must be a 64-bit integer{at_least}, got {_shown(v)}")
    return n


def _shown(v: Any) -> str:
    """A JSON value for a message, cut short (a huge integer as its number of digits)."""
    return shown_number(v) if isinstance(v, int) and not isinstance(v, bool) else f"{v!r:.40}"


def quat_matrix(q: Sequence[float]) -> np.ndarray:
    """Rotation matrix ``[3, 3]`` of a unit quaternion given as glTF orders it, (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _numbers(v: Any, n: int) -> list[float] | None:
    if isinstance(v, list) and len(v) == n and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        if not all(_finite(x) for x in v):
            return None
        return [float(x) for x in v]
    return None


def _node_matrix(node: dict[str, Any]) -> np.ndarray:
    m = _numbers(node.get("matrix"), 16)
    if m is not None:
        return np.array(m).reshape(4, 4).T  # glTF stores column-major
    out = np.eye(4)
    t = _numbers(node.get("translation"), 3) or [0.0, 0.0, 0.0]
    r = _numbers(node.get("rotation"), 4) or [0.0, 0.0, 0.0, 1.0]
    s = _numbers(node.get("scale"), 3) or [1.0, 1.0, 1.0]
    out[:3, :3] = quat_matrix(r) @ np.diag(s)
    out[:3, 3] = t
    return out


def box_corners(lo: Sequence[float] | np.ndarray, hi: Sequence[float] | np.ndarray) -> np.ndarray:
    """The 8 corners ``[8, 3]`` of the box ``lo``..``hi``."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], dtype=float)


def _read_chunks(path: Path, data: bytes) -> tuple[bytes, bytes | None]:
    if len(data) < 20:
        raise _fail(path, f"is {len(data)} bytes, too short for a GLB file (a 12-byte header and a JSON chunk)")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC:
        raise _fail(path, f"is not a binary glTF file (it starts with {data[:4]!r}, not b'glTF')")
    if version != 2:
        raise _fail(path, f"is glTF version {version}; only glTF 2.0 is read")
    if length > len(data):
        raise _fail(path, f"is truncated: the header says {length:,} bytes, the file has {len(data):,}")
    pos, json_chunk, bin_chunk = 12, None, None
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, pos)
        if pos + 8 + clen > length:
            raise _fail(path, f"is truncated: a chunk at byte {pos} claims {clen:,} bytes beyond the file's end")
        chunk = data[pos + 8 : pos + 8 + clen]
        if ctype == CHUNK_JSON and json_chunk is None:
            json_chunk = chunk
        elif ctype == CHUNK_BIN and bin_chunk is None:
            bin_chunk = chunk
        pos += 8 + clen
    if json_chunk is None:
        raise _fail(path, "has no JSON chunk")
    return json_chunk, bin_chunk


def _positions(path: Path, gltf: dict[str, Any], acc: dict[str, Any], bin_chunk: bytes | None) -> np.ndarray:
    """Vertices ``[n, 3]`` of a float32 VEC3 accessor stored in the GLB's binary chunk."""
    views = _list(path, gltf, "bufferViews", "", "buffer views")
    bv_i = acc.get("bufferView")
    if (
        acc.get("componentType") != FLOAT
        or acc.get("type") != "VEC3"
        or not isinstance(bv_i, int)
        or not 0 <= bv_i < len(views)
        or bin_chunk is None
    ):
        raise _fail(
            path, "a POSITION accessor has no min/max and no float32 VEC3 data in the binary chunk to compute them from"
        )
    bv = views[bv_i]
    if not isinstance(bv, dict):
        raise _fail(
            path, f"bufferViews[{bv_i}] must be a JSON object (buffer, byteOffset, byteLength), got {_shown(bv)}"
        )
    count = _int(path, acc.get("count", 0), "a POSITION accessor's count (its number of vertices)", minimum=0)
    stride = _int(path, bv.get("byteStride") or 12, f"bufferViews[{bv_i}].byteStride")
    start = _int(path, bv.get("byteOffset", 0), f"bufferViews[{bv_i}].byteOffset") + _int(
        path, acc.get("byteOffset", 0), "a POSITION accessor's byteOffset"
    )
    end = start + (count - 1) * stride + 12 if count else start
    if bv.get("buffer", 0) != 0 or start < 0 or stride < 12 or end > len(bin_chunk):
        raise _fail(path, "a POSITION accessor points outside the binary chunk")
    if count == 0:
        return np.zeros((0, 3))
    arr = np.lib.stride_tricks.as_strided(
        np.frombuffer(bin_chunk, dtype="<f4", offset=start, count=(end - start) // 4),
        shape=(count, 3),
        strides=(stride, 4),
    )
    return np.asarray(arr, dtype=float)


def read_glb(path: str | Path, limits: InputLimits | None = None) -> GlbInfo:
    """Bounds and materials of one ``.glb`` asset (see the module docstring).

    Raises:
        GlbError: not a GLB 2.0 file, truncated, a JSON chunk that is not JSON (or too deep), no mesh positions.
        FileNotFoundError: no such file.
    """
    p = Path(path)
    limits = limits or InputLimits.from_env()
    if p.is_dir():
        raise _fail(p, "is a folder, not a .glb file", "point at the asset's .glb file")
    size = p.stat().st_size
    if size > limits.max_input_bytes:
        raise _fail(
            p,
            f"is {size:,} bytes, over the limit of {limits.max_input_bytes:,} (FRAME_MAX_INPUT_BYTES)",
            "raise the limit with --max-input-bytes N if the asset is genuine",
        )
    json_chunk, bin_chunk = _read_chunks(p, p.read_bytes())
    gltf = _parse_json_chunk(p, json_chunk, limits)
    meshes, nodes = gltf.get("meshes") or [], gltf.get("nodes") or []
    accessors, materials = gltf.get("accessors") or [], gltf.get("materials") or []
    if not all(isinstance(x, list) for x in (meshes, nodes, accessors, materials)):
        raise _fail(p, "meshes, nodes, accessors and materials must be lists")
    placements = _placements(p, gltf, nodes, limits) if nodes else [(i, np.eye(4)) for i in range(len(meshes))]
    pts: list[np.ndarray] = []
    weights: dict[int, float] = {}
    for mi, m in placements:
        if not 0 <= mi < len(meshes) or not isinstance(meshes[mi], dict):
            raise _fail(p, f"a node draws mesh {mi}, which does not exist")
        for k, prim in enumerate(_list(p, meshes[mi], "primitives", f"meshes[{mi}]", "primitives")):
            if not isinstance(prim, dict):
                continue
            attributes = prim.get("attributes") or {}
            if not isinstance(attributes, dict):
                raise _fail(
                    p,
                    f"meshes[{mi}].primitives[{k}].attributes must be a JSON object (attribute name -> accessor "
                    f'index, e.g. {{"POSITION": 0}}), got {_shown(attributes)}',
                )
            ai = attributes.get("POSITION")
            if not isinstance(ai, int) or not 0 <= ai < len(accessors) or not isinstance(accessors[ai], dict):
                continue
            acc = accessors[ai]
            lo, hi = _numbers(acc.get("min"), 3), _numbers(acc.get("max"), 3)
            local = box_corners(lo, hi) if lo is not None and hi is not None else _positions(p, gltf, acc, bin_chunk)
            if local.shape[0] == 0:
                continue
            pts.append(local @ m[:3, :3].T + m[:3, 3])
            mat = prim.get("material")
            if isinstance(mat, int) and 0 <= mat < len(materials):
                n_vertices = _int(p, acc.get("count", 0) or 0, "a POSITION accessor's count (its number of vertices)")
                weights[mat] = weights.get(mat, 0.0) + float(max(n_vertices, 1))
    if not pts:
        raise _fail(p, "has no mesh primitive with vertex positions, so the asset has no size")
    allp = np.concatenate(pts)
    if not np.isfinite(allp).all():
        raise _fail(p, "has non-finite vertex bounds")
    lo3, hi3 = allp.min(axis=0), allp.max(axis=0)
    mats = [_material(materials[i], weights[i]) for i in sorted(weights) if isinstance(materials[i], dict)]
    return GlbInfo(
        (float(lo3[0]), float(lo3[1]), float(lo3[2])), (float(hi3[0]), float(hi3[1]), float(hi3[2])), mats, len(pts)
    )


def _parse_json_chunk(p: Path, json_chunk: bytes, limits: InputLimits) -> dict[str, Any]:
    """The glTF document of the JSON chunk (UTF-8, trailing padding stripped, within the depth limit)."""
    try:
        text = json_chunk.decode("utf-8").rstrip(" \x00")
        check_json_depth(text, "the GLB's JSON chunk", limits)
        gltf = json.loads(text)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise _fail(p, f"its JSON chunk cannot be read ({type(exc).__name__}: {str(exc)[:120]})") from None
    if not isinstance(gltf, dict):
        raise _fail(p, "its JSON chunk is not a JSON object")
    return gltf


def _placements(p: Path, gltf: dict[str, Any], nodes: list[Any], limits: InputLimits) -> list[tuple[int, np.ndarray]]:
    """(mesh index, node-to-asset transform ``[4, 4]``) of every mesh the default scene's node hierarchy draws.

    The roots are the default scene's nodes, else every node that is no other node's child; the walk is bounded by
    ``limits.max_json_depth`` (nesting) and ``limits.max_elements`` (nodes visited).
    """
    placements: list[tuple[int, np.ndarray]] = []
    scenes = gltf.get("scenes") or []
    sc = gltf.get("scene", 0)
    if (
        isinstance(scenes, list)
        and scenes
        and isinstance(sc, int)
        and 0 <= sc < len(scenes)
        and isinstance(scenes[sc], dict)
    ):
        roots = [r for r in _list(p, scenes[sc], "nodes", f"scenes[{sc}]", "root node indices") if isinstance(r, int)]
    else:
        children = {
            c
            for i, n in enumerate(nodes)
            if isinstance(n, dict)
            for c in _list(p, n, "children", f"nodes[{i}]", "child node indices")
            if isinstance(c, int)
        }
        roots = [i for i in range(len(nodes)) if i not in children]
    stack = [(r, np.eye(4), 0) for r in roots]
    seen = 0
    while stack:
        i, parent, depth = stack.pop()
        seen += 1
        if (
            not 0 <= i < len(nodes)
            or not isinstance(nodes[i], dict)
            or depth > limits.max_json_depth
            or seen > limits.max_elements
        ):
            raise _fail(
                p,
                f"its node hierarchy is broken (node {i}: missing, not an object, or nested/repeated "
                "beyond the limits)",
            )
        m = parent @ _node_matrix(nodes[i])
        mesh = nodes[i].get("mesh")
        if isinstance(mesh, int):
            placements.append((mesh, m))
        children_i = _list(p, nodes[i], "children", f"nodes[{i}]", "child node indices")
        stack.extend((c, m, depth + 1) for c in children_i if isinstance(c, int))
    return placements


def _material(m: dict[str, Any], weight: float) -> GlbMaterial:
    raw = m.get("pbrMetallicRoughness")
    pbr: dict[str, Any] = raw if isinstance(raw, dict) else {}
    base = _numbers(pbr.get("baseColorFactor"), 4) or [1.0, 1.0, 1.0, 1.0]
    textured = "metallicRoughnessTexture" in pbr

    def factor(key: str) -> float | None:
        if textured:
            return None
        v = pbr.get(key, 1.0)
        if isinstance(v, int | float) and not isinstance(v, bool) and _finite(v):
            return min(max(float(v), 0.0), 1.0)
        return None

    raw_name = m.get("name")
    name = raw_name if isinstance(raw_name, str) else ""
    return GlbMaterial(
        name=name,
        base_color=(base[0], base[1], base[2], base[3]),
        metallic=factor("metallicFactor"),
        roughness=factor("roughnessFactor"),
        weight=weight,
    )


def write_glb(
    path: str | Path,
    boxes: Sequence[tuple[Sequence[float], Sequence[float], int]],
    materials: Sequence[dict[str, Any]],
    nodes: Sequence[dict[str, Any]] | None = None,
    with_min_max: bool = True,
) -> Path:
    """Write a small valid GLB: one mesh per box (8 vertices, 12 triangles), for tests and examples.

    Args:
        path: the file to write.
        boxes: ``(lo [3], hi [3], material index)`` per mesh.
        materials: glTF material objects (``{"name": ..., "pbrMetallicRoughness": {...}}``).
        nodes: glTF nodes (default: one node per mesh, identity transform); the scene lists the nodes that are no
            other node's child.
        with_min_max: write the POSITION accessors' ``min``/``max`` (glTF requires them; False tests the fallback).
    """
    tri = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ],
        dtype="<u2",
    )
    blob = bytearray()
    views, accessors, meshes = [], [], []
    for lo, hi, mat in boxes:
        v = box_corners(lo, hi).astype("<f4")
        off = len(blob)
        blob += v.tobytes()
        views.append({"buffer": 0, "byteOffset": off, "byteLength": v.nbytes})
        acc: dict[str, Any] = {"bufferView": len(views) - 1, "componentType": FLOAT, "count": 8, "type": "VEC3"}
        if with_min_max:
            acc["min"], acc["max"] = [float(x) for x in v.min(axis=0)], [float(x) for x in v.max(axis=0)]
        accessors.append(acc)
        off = len(blob)
        blob += tri.tobytes()
        while len(blob) % 4:
            blob += b"\x00"
        views.append({"buffer": 0, "byteOffset": off, "byteLength": tri.nbytes})
        accessors.append(
            {"bufferView": len(views) - 1, "componentType": 5123, "count": int(tri.size), "type": "SCALAR"}
        )
        meshes.append(
            {
                "primitives": [
                    {"attributes": {"POSITION": len(accessors) - 2}, "indices": len(accessors) - 1, "material": mat}
                ]
            }
        )
    node_list: list[dict[str, Any]] = list(nodes) if nodes is not None else [{"mesh": i} for i in range(len(meshes))]
    children = {c for n in node_list for c in n.get("children", [])}
    gltf = {
        "asset": {"version": "2.0", "generator": "frame-retrieval tests"},
        "scene": 0,
        "scenes": [{"nodes": [i for i in range(len(node_list)) if i not in children]}],
        "nodes": node_list,
        "meshes": meshes,
        "materials": list(materials),
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    js = json.dumps(gltf).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), CHUNK_JSON) + js + struct.pack("<II", len(blob), CHUNK_BIN) + bytes(blob)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(struct.pack("<III", GLB_MAGIC, 2, 12 + len(body)) + body)
    return out


__all__ = ["GlbError", "GlbInfo", "GlbMaterial", "box_corners", "quat_matrix", "read_glb", "write_glb"]

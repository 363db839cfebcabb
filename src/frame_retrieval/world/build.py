"""``build_world``: generate the embedded synthetic world into a folder, deterministically for a seed.

Layout of a world folder (it *is* a memory root, so every command that takes a memory also takes a world)::

    DIR/memory.db                       the scene memories, one per house (an SQLite memory, memory.db.DbStore)
    DIR/world.json                      name "frame-synthetic", seed, size, generator version, synthetic: true,
                                        perception (calibration) parameters, inventory parameters, counts
    DIR/assets.json                     the catalogue: raw metadata of every asset (no labels)
    DIR/text_tower.safetensors          the simulated text tower (projection weight, modality offset)
    DIR/cache/embeddings/               sentence-encoder cache (concept phrases and captions), reused on rebuild

Labels come from :func:`frame_retrieval.attributes.label_asset` on each asset's metadata.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from frame_retrieval._io import atomic_write_text
from frame_retrieval._wording import fix
from frame_retrieval.world import captions as captioner
from frame_retrieval.world.catalogue import (
    CATALOGUE_SCALE,
    CATEGORIES,
    OPAQUE_SHADER_RATE,
    POPULARITY_EXPONENT,
    STYLES,
    Asset,
    build_catalogue,
)
from frame_retrieval.world.houses import OOV_RATE_SCALE, RATE_SCALE, ROOM_PLAN, AssetPicker, House, generate_house
from frame_retrieval.world.perception import TOWER_FILE, PerceptionConfig, VisualProjection, VisualTextTower, concepts

logger = logging.getLogger(__name__)

WORLD_NAME = "frame-synthetic"
GENERATOR_VERSION = "1.0.0"
WORLD_FILE = "world.json"
ASSETS_FILE = "assets.json"
CACHE_DIR = "cache/embeddings"
#: houses per world size
N_HOUSES: dict[str, int] = {"full": 168, "small": 24}
WorldSize = Literal["small", "full"]
#: files and folders a world owns in its folder (removed before a rebuild)
# what a rebuild replaces (memory.json and scenes/ are the memory of worlds built before the database store)
_OWNED = ("memory.json", "scenes", WORLD_FILE, ASSETS_FILE, TOWER_FILE)


class WorldError(ValueError):
    """A user-facing problem with building or reading a world (bad size, occupied folder, missing files)."""


def is_world(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds an embedded world (a ``world.json`` with the world's name)."""
    p = Path(path) / WORLD_FILE
    if not p.is_file():
        return False
    try:
        return bool(json.loads(p.read_text(encoding="utf-8")).get("name") == WORLD_NAME)
    except (OSError, json.JSONDecodeError, AttributeError):
        return False


def read_world_meta(world_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``world.json`` of a world folder.

    Raises:
        WorldError: the folder holds no embedded world.
    """
    p = Path(world_dir) / WORLD_FILE
    if not p.is_file():
        raise WorldError(f"'{world_dir}' holds no embedded world (no {WORLD_FILE}). Build one with: frame world build --size small --out {world_dir}")
    meta: dict[str, Any] = json.loads(p.read_text(encoding="utf-8"))
    return meta


def _prepare_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise WorldError(f"The output path '{out}' is a file; pass a folder (it is created if missing).")
    if out.is_dir() and any(out.iterdir()) and not is_world(out) and not force:
        raise WorldError(
                f"The output folder '{out}' is not empty and holds no embedded world; refusing to write into it. "
                + fix("Choose an empty or new folder, or pass force=True to write the world there anyway.",
                      "Choose an empty or new --out folder, or pass --force to write the world there anyway.")
            )
    for name in _OWNED:
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
    out.mkdir(parents=True, exist_ok=True)


def _asset_meta(asset: Asset) -> Any:
    from frame_retrieval.attributes import AssetMeta, MaterialPart

    return AssetMeta(
        asset_id=asset.asset_id,
        category=asset.category,
        dims=asset.dims,
        materials=tuple(MaterialPart(p.shader, p.roughness, p.metallic, p.weight) for p in asset.parts),
        articulatable=asset.articulatable,
        super_category=asset.super_category,
    )


def asset_labels(asset: Asset) -> dict[str, bool]:
    """The attribute labels of an asset: :func:`frame_retrieval.attributes.label_asset` of its raw metadata."""
    from frame_retrieval.attributes import label_asset

    return label_asset(_asset_meta(asset))


def _bar(iterable: Any, progress: bool, desc: str, unit: str) -> Any:
    from frame_retrieval._progress import progress_iter

    return progress_iter(iterable, desc, unit, enabled=progress, leave=True)


def _round3(v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (round(float(v[0]), 4), round(float(v[1]), 4), round(float(v[2]), 4))


def _asset_features(
    seed: int,
    assets: list[Any],
    used: list[str],
    index_of: dict[str, int],
    enc: Any,
    cache: Any,
    cfg: PerceptionConfig,
    progress: bool,
) -> tuple[dict[str, tuple[str, str]], np.ndarray, np.ndarray, int]:
    """(captions per used asset, their embeddings ``[n_used, d]`` in ``used`` order, the visual base of each used
    asset ``[n_used, d]`` (normalised concept sum + appearance noise), the text dimension ``d``)."""
    from frame_retrieval.encoders import cached_encode

    # 2. captions and concepts per used asset (each from its own random stream)
    caps: dict[str, tuple[str, str]] = {}
    conc: dict[str, list[tuple[str, float]]] = {}
    for aid in used:
        a = assets[index_of[aid]]
        caps[aid] = captioner.caption_asset(a, np.random.default_rng([seed, 4, index_of[aid]]))
        conc[aid] = concepts(a, np.random.default_rng([seed, 3, index_of[aid]]), cfg)
    phrases = sorted({t for cs in conc.values() for t, _ in cs})
    cap_texts = [caps[a][0] for a in used]
    phrase_vecs = cached_encode(enc, phrases, cache, progress=progress)
    cap_vecs = cached_encode(enc, cap_texts, cache, progress=progress)
    pidx = {t: i for i, t in enumerate(phrases)}
    text_dim = int(phrase_vecs.shape[1])

    # 3. per-asset visual base: normalised concept sum + appearance noise
    base = np.zeros((len(used), text_dim), dtype=np.float64)
    for j, aid in enumerate(used):
        s = np.zeros(text_dim, dtype=np.float64)
        for t, w in conc[aid]:
            s += w * phrase_vecs[pidx[t]]
        s /= max(float(np.linalg.norm(s)), 1e-12)
        g = np.random.default_rng([seed, 6, index_of[aid]]).standard_normal(text_dim) / np.sqrt(text_dim)
        base[j] = s + cfg.appearance_noise * g
    return caps, cap_vecs, base, text_dim


def _world_info(seed: int, size: str, encoder: str, text_dim: int, visual_dim: int, houses: list[House],
                n_assets: int, n_used: int, cfg: PerceptionConfig) -> dict[str, Any]:
    """The ``world.json`` document: identity, files, counts and every calibration constant of the generator."""
    from frame_retrieval.memory.db import DB_NAME

    info = {
        "name": WORLD_NAME,
        "seed": seed,
        "size": size,
        "version": GENERATOR_VERSION,
        "synthetic": True,
        "description": "Embedded synthetic stand-in for HSSD with simulated perception; numbers from it are synthetic.",
        "memory_root": ".",
        "files": {"assets": ASSETS_FILE, "text_tower": TOWER_FILE, "memory": DB_NAME},
        "encoder": encoder,
        "text_dim": text_dim,
        "visual_dim": visual_dim,
        "counts": {
            "houses": len(houses),
            "objects": sum(len(h.objects) for h in houses),
            "rooms": sum(len(h.rooms) for h in houses),
            "edges": sum(len(h.edges) for h in houses),
            "assets": n_assets,
            "assets_used": n_used,
            "categories": len(CATEGORIES),
        },
        "calibration": {
            "perception": asdict(cfg),
            "captioner": {
                "p_type_synonym": captioner.P_TYPE_SYNONYM,
                "p_type_confusion": captioner.P_TYPE_CONFUSION,
                "p_material_omit": captioner.P_MATERIAL_OMIT,
                "p_material_confuse": captioner.P_MATERIAL_CONFUSE,
                "p_size_word": captioner.P_SIZE_WORD,
            },
            "inventory": {
                "catalogue_scale": CATALOGUE_SCALE[size],
                "popularity_exponent": POPULARITY_EXPONENT,
                "opaque_shader_rate": OPAQUE_SHADER_RATE,
                "rate_scale": RATE_SCALE,
                "oov_rate_scale": OOV_RATE_SCALE,
                "room_plan": [list(r) for r in ROOM_PLAN],
            },
        },
    }
    return info


@dataclass(frozen=True)
class _WorldFeatures:
    """What every scene of a world build reads per used asset: captions, caption embeddings ``[n_used, d]``, the
    visual base ``[n_used, d]`` and its row, labels; and the visual projection."""

    caps: dict[str, tuple[str, str]]
    cap_vecs: np.ndarray
    base: np.ndarray
    row_of: dict[str, int]
    labels: dict[str, dict[str, bool]]
    projection: Any


def _house_scenes(houses: list[House], seed: int, f: _WorldFeatures, cfg: PerceptionConfig,
                  world_meta: dict[str, Any], encoder: str, progress: bool) -> Iterator[Any]:
    """The scene of each house: objects with labels and captions, ``visual`` (the asset's base + view noise,
    projected) and ``text`` arrays, edges, rooms."""
    from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene

    for i, h in enumerate(_bar(houses, progress, desc="world build: scenes", unit="scene")):
        rows = np.array([f.row_of[p.asset.asset_id] for p in h.objects], dtype=np.int64)
        text_dim = f.base.shape[1]
        view = np.random.default_rng([seed, 5, i]).standard_normal((len(rows), text_dim)) / np.sqrt(text_dim)
        z = f.base[rows] + cfg.view_noise * view
        visual = f.projection.project(z.astype(np.float32))
        text = f.cap_vecs[rows]
        objs = [
            ObjectNode(
                object_id=p.object_id,
                asset_id=p.asset.asset_id,
                category=p.asset.category,
                labels=dict(f.labels[p.asset.asset_id]),
                center=_round3(p.center),
                size=_round3(p.size),
                room=p.room_id,
                caption=f.caps[p.asset.asset_id][0],
                short_caption=f.caps[p.asset.asset_id][1],
                extra={"placement": p.placement, "super_category": p.asset.super_category},
            )
            for p in h.objects
        ]
        scene = Scene(
            scene_id=h.house_id,
            objects=objs,
            arrays={"visual": visual, "text": np.ascontiguousarray(text, dtype=np.float32)},
            edges=[Edge(a, r, b) for a, r, b in h.edges],
            rooms=[Room(rid, rtype) for rid, rtype, _ in h.rooms],
            meta={**world_meta, "house_style": h.style, "text_encoder": encoder},
        )
        yield scene


def _check_size_and_seed(size: str, seed: object) -> int:
    """The seed as an int, or a :class:`WorldError` for an unknown size or a seed that is not an integer >= 0."""
    if size not in N_HOUSES:
        raise WorldError(f"Unknown world size {size!r}; allowed: {', '.join(repr(s) for s in N_HOUSES)}.")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise WorldError(f"The world seed must be an integer >= 0; got {seed!r}.")
    return int(seed)


def build_world(
    size: WorldSize,
    seed: int,
    out: str | os.PathLike[str],
    progress: bool = False,
    *,
    force: bool = False,
    encoder: Any = None,
    cache_dir: str | os.PathLike[str] | None = None,
    perception: PerceptionConfig | None = None,
) -> Path:
    """Build the embedded world into ``out`` (deterministic: same size and seed, same bytes on one machine).

    Args:
        size: ``"full"`` (168 houses) or ``"small"`` (24 houses, for tests).
        seed: any integer >= 0.
        out: the world folder; created if missing. A folder that already holds a world is rebuilt in place.
        progress: report progress on stderr (a bar on a terminal, plain lines in a log; see ``frame_retrieval._progress``).
        force: write into a non-empty folder that holds no world.
        encoder: the sentence encoder (a ``TextEncoder``); default the bundled MiniLM.
        cache_dir: the embedding cache; default ``out/cache/embeddings``.
        perception: perception-noise parameters; default :class:`PerceptionConfig` (the calibrated values).

    Returns:
        the world folder (also a memory root).

    Raises:
        WorldError: bad size/seed or an occupied output folder.
    """
    seed = _check_size_and_seed(size, seed)
    cfg = perception or PerceptionConfig()
    out_p = Path(out)
    _prepare_out(out_p, force)
    t0 = time.perf_counter()

    from frame_retrieval.encoders import EmbeddingCache, load_text_encoder
    from frame_retrieval.memory.db import DB_NAME, write_scenes
    enc = encoder if encoder is not None else load_text_encoder(None)
    cache = EmbeddingCache(Path(cache_dir) if cache_dir is not None else out_p / CACHE_DIR)

    # 1. catalogue and houses
    assets = build_catalogue(np.random.default_rng([seed, 1]), size)
    index_of = {a.asset_id: i for i, a in enumerate(assets)}
    picker = AssetPicker(assets)
    houses: list[House] = [
        generate_house(np.random.default_rng([seed, 2, i]), f"house_{i:03d}", picker, STYLES)
        for i in _bar(range(N_HOUSES[size]), progress, desc="world build: houses", unit="house")
    ]
    used = sorted({p.asset.asset_id for h in houses for p in h.objects}, key=lambda a: index_of[a])
    logger.info("world: %d houses, %d objects, %d of %d assets used", len(houses), sum(len(h.objects) for h in houses), len(used), len(assets))

    # 2.-3. captions, caption embeddings and each used asset's visual base
    caps, cap_vecs, base, text_dim = _asset_features(seed, assets, used, index_of, enc, cache, cfg, progress)
    row_of = {aid: j for j, aid in enumerate(used)}
    projection = VisualProjection.seeded(seed, text_dim, cfg)
    labels = {aid: asset_labels(assets[index_of[aid]]) for aid in used}

    # 4. scenes
    world_meta = {"world": WORLD_NAME, "seed": seed, "size": size, "version": GENERATOR_VERSION, "synthetic": True}

    memory_meta = {**world_meta, "source": WORLD_NAME, "encoder": enc.name, "text_encoder": enc.name}
    features = _WorldFeatures(caps, cap_vecs, base, row_of, labels, projection)
    write_scenes(out_p / DB_NAME, memory_meta,
                 _house_scenes(houses, seed, features, cfg, world_meta, enc.name, progress),
                 force=True)

    # 5. text tower, catalogue, world.json
    tower_meta = {**world_meta, "encoder": enc.name, "text_dim": text_dim, "visual_dim": projection.dim}
    projection.save(out_p / TOWER_FILE, tower_meta)
    atomic_write_text(
        out_p / ASSETS_FILE,
        json.dumps({**world_meta, "assets": [a.to_json() for a in assets]}, indent=1) + "\n",
    )
    info = _world_info(seed, size, enc.name, text_dim, projection.dim, houses, len(assets), len(used), cfg)
    atomic_write_text(out_p / WORLD_FILE, json.dumps(info, indent=2) + "\n")
    logger.info("world built in %.1f s: %s", time.perf_counter() - t0, out_p)
    return out_p


def load_visual_text_tower(world_dir: str | os.PathLike[str], encoder: Any = None) -> VisualTextTower:
    """The world's simulated text tower: any text into the simulated visual space.

    Args:
        world_dir: a world folder made by :func:`build_world`.
        encoder: the sentence encoder; default the bundled MiniLM (must be the one the world was built with).

    Returns:
        a ``TextEncoder``-like object: ``name``, ``dim`` (the visual dimension), ``encode(texts) -> [n, dim]``.

    Raises:
        WorldError: no world or no tower file there, or an encoder other than the world's.
    """
    meta = read_world_meta(world_dir)
    path = Path(world_dir) / meta.get("files", {}).get("text_tower", TOWER_FILE)
    if not path.is_file():
        raise WorldError(f"The world '{world_dir}' has no text tower file '{path.name}'. Rebuild it with: frame world build --out {world_dir}")
    projection, _ = VisualProjection.load(path)
    if encoder is None:
        from frame_retrieval.encoders import load_text_encoder

        encoder = load_text_encoder(None)
    if encoder.name != meta.get("encoder"):
        raise WorldError(
            f"The world '{world_dir}' was built with encoder {meta.get('encoder')!r}, but {encoder.name!r} was given; "
            "its text tower only works with the same sentence encoder."
        )
    return VisualTextTower(projection, encoder, int(meta["seed"]))

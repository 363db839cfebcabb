"""Simulated perception: a frozen "image encoder" and its text tower, built on a real sentence encoder.

The simulated visual embedding of an asset is a salience-weighted sum of the real encoder's (MiniLM) embeddings
of the asset's *true* visual concepts: its category noun and sub-type, the look of each material part, shape and
size words derived from its (noisily perceived) dimensions, its finish (roughness), metallic sheen, movable
parts, colour and style. Each family has its own salience and corruption (materials the weakest: omitted or
confused with look-alike materials; categories sometimes blended with a look-alike category), then per-asset
appearance noise and a small per-instance view noise are added. A fixed seeded random projection with a tanh
nonlinearity maps the 384-d sum into the visual space (1152-d by default), followed by l2 normalisation.

The text tower maps any text through the same projection (the encoder's embedding of the text, projected, plus a
fixed modality offset), so zero-shot text-image similarity is meaningful but imperfect.

Nothing here reads an attribute label: perception sees the asset's physical description, the labels are made
from metadata by :mod:`frame_retrieval.attributes`.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval.world.catalogue import CATEGORY_BY_NAME, MATERIAL_CONFUSIONS, MATERIAL_KINDS, Asset

logger = logging.getLogger(__name__)

TOWER_FILE = "text_tower.safetensors"


@dataclass(frozen=True)
class PerceptionConfig:
    """The perception-noise parameters (the only knobs calibrated against the probe AP targets).

    Salience (``s_*``) scales a concept family's share of the embedding; corruption rates are per asset.
    """

    s_category: float = 0.8
    s_subtype: float = 0.4
    p_category_confusion: float = 0.3
    s_material: float = 0.14
    material_area_power: float = 0.6
    p_material_omit: float = 0.4
    p_material_confuse: float = 0.6
    s_size: float = 0.75
    s_shape: float = 0.65
    size_perception_sd: float = 0.15
    s_finish: float = 0.35
    roughness_perception_sd: float = 0.15
    s_metallic: float = 0.6
    metallic_perception_sd: float = 0.12
    s_articulation: float = 0.55
    p_articulation_omit: float = 0.12
    p_articulation_false: float = 0.04
    s_colour: float = 0.45
    s_style: float = 0.35
    appearance_noise: float = 0.9
    view_noise: float = 0.12
    projection_gain: float = 1.4
    modality_gap: float = 0.35
    visual_dim: int = 1152

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not (isinstance(v, int | float) and math.isfinite(float(v)) and float(v) >= 0.0):
                raise ValueError(f"PerceptionConfig.{k} must be a finite number >= 0; got {v!r}.")
        for k in ("p_category_confusion", "p_material_omit", "p_material_confuse", "p_articulation_omit", "p_articulation_false"):
            if float(getattr(self, k)) > 1.0:
                raise ValueError(f"PerceptionConfig.{k} is a probability and must be in [0, 1]; got {getattr(self, k)!r}.")
        if int(self.visual_dim) < 8:
            raise ValueError(f"PerceptionConfig.visual_dim must be >= 8; got {self.visual_dim!r}.")


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


#: overall-scale words and the largest extent (metres) each is centred on
_SCALE_WORDS: tuple[tuple[str, float], ...] = (
    ("a tiny object", 0.12),
    ("a small object", 0.35),
    ("a medium-sized object", 0.85),
    ("a large object", 1.7),
    ("a very large object", 2.6),
)


def concepts(asset: Asset, rng: np.random.Generator, cfg: PerceptionConfig) -> list[tuple[str, float]]:
    """The visual concepts of one asset as (phrase, weight), corrupted by perception noise.

    Args:
        asset: the catalogue asset.
        rng: the asset's own random stream (so the result does not depend on other assets).
        cfg: the perception parameters.

    Returns:
        phrases with their (non-negative) salience weights.
    """
    spec = CATEGORY_BY_NAME[asset.category]
    out: list[tuple[str, float]] = []
    # category (sometimes blended with a look-alike category) and sub-type
    if spec.confusable and rng.random() < cfg.p_category_confusion:
        other = CATEGORY_BY_NAME[spec.confusable[int(rng.integers(len(spec.confusable)))]]
        lam = float(rng.uniform(0.35, 0.8))
        out.append((f"a {spec.noun}", cfg.s_category * (1 - lam)))
        out.append((f"a {other.noun}", cfg.s_category * lam))
    else:
        out.append((f"a {spec.noun}", cfg.s_category))
    out.append((f"a {asset.subtype}", cfg.s_subtype))
    # materials: salience grows with the part's surface share; omitted or confused per part
    for p in asset.parts:
        if rng.random() < cfg.p_material_omit:
            continue
        look = p.look
        if rng.random() < cfg.p_material_confuse:
            alt = MATERIAL_CONFUSIONS[p.kind]
            kind = alt[int(rng.integers(len(alt)))]
            styles = MATERIAL_KINDS[kind]
            look = styles[int(rng.integers(len(styles)))].look
        out.append((f"made of {look}", cfg.s_material * p.weight ** cfg.material_area_power))
    # size and shape from perceived dimensions
    w, d, h = (x * math.exp(float(rng.normal(0.0, cfg.size_perception_sd))) for x in asset.dims)
    horiz = max(w, d)
    extent = max(horiz, h)
    memb = [math.exp(-((math.log(extent) - math.log(c)) ** 2) / (2 * 0.4**2)) for _, c in _SCALE_WORDS]
    tot = sum(memb) or 1.0
    for (word, _), m in zip(_SCALE_WORDS, memb, strict=True):
        if m / tot > 0.02:
            out.append((word, cfg.s_size * m / tot))
    shape = (
        ("a tall object", _sigmoid((h - 1.35) / 0.12) * _sigmoid((h / max(horiz, 1e-3) - 1.0) / 0.15)),
        ("a low object close to the ground", _sigmoid((0.42 - h) / 0.06) * _sigmoid((0.5 - h / max(horiz, 1e-3)) / 0.08)),
        ("a wide object", _sigmoid((horiz - 1.45) / 0.12)),
        ("a narrow object", _sigmoid((0.5 - horiz) / 0.1)),
    )
    for word, m in shape:
        if m > 0.02:
            out.append((word, cfg.s_shape * m))
    # finish, metallic sheen, movable parts
    tot_w = sum(p.weight for p in asset.parts) or 1.0
    r = sum(p.weight * p.roughness for p in asset.parts) / tot_w + float(rng.normal(0.0, cfg.roughness_perception_sd))
    for word, m in (
        ("a glossy polished surface", _sigmoid((0.33 - r) / 0.06)),
        ("a satin finish", math.exp(-((r - 0.5) ** 2) / (2 * 0.1**2))),
        ("a matte surface", _sigmoid((r - 0.67) / 0.06)),
    ):
        if m > 0.02:
            out.append((word, cfg.s_finish * m))
    metal = sum(p.weight**0.5 * p.metallic for p in asset.parts) / max(sum(p.weight**0.5 for p in asset.parts), 1e-6)
    metal = metal + float(rng.normal(0.0, cfg.metallic_perception_sd))
    if metal > 0.05:
        out.append(("a shiny metallic finish", cfg.s_metallic * min(1.0, metal * 1.6)))
    has_moving = asset.articulatable and rng.random() >= cfg.p_articulation_omit
    if has_moving or (not asset.articulatable and rng.random() < cfg.p_articulation_false):
        out.append(("with doors and drawers that open", cfg.s_articulation))
    out.append((f"{asset.colour} colour", cfg.s_colour))
    out.append((f"{asset.style} style", cfg.s_style))
    return out


class VisualProjection:
    """The fixed random map from the 384-d sentence space into the simulated visual space.

    ``project(z)`` = l2norm(tanh(gain * W @ l2norm(z))); ``text(z)`` adds the modality offset before normalising.
    W is ``[visual_dim, text_dim]`` with N(0, 1) entries (so ``W @ unit`` has unit-variance coordinates).
    """

    def __init__(self, weight: np.ndarray, offset: np.ndarray, gain: float, gap: float) -> None:
        self.weight = np.ascontiguousarray(weight, dtype=np.float32)
        self.offset = np.ascontiguousarray(offset, dtype=np.float32)
        self.gain = float(gain)
        self.gap = float(gap)

    @classmethod
    def seeded(cls, seed: int, text_dim: int, cfg: PerceptionConfig) -> VisualProjection:
        rng = np.random.default_rng([seed, 99])
        w = rng.standard_normal((int(cfg.visual_dim), text_dim)).astype(np.float32)
        off = rng.standard_normal(int(cfg.visual_dim)).astype(np.float32)
        off /= np.linalg.norm(off)
        return cls(w, off, cfg.projection_gain, cfg.modality_gap)

    @property
    def dim(self) -> int:
        return int(self.weight.shape[0])

    def _phi(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=np.float32)
        z = z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
        h = np.tanh(self.gain * (z @ self.weight.T))
        return np.asarray(h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12), dtype=np.float32)

    def project(self, z: np.ndarray) -> np.ndarray:
        """Visual embeddings ``[n, visual_dim]`` (unit rows) of 384-d concept sums ``z`` ``[n, text_dim]``."""
        return self._phi(z)

    def text(self, e: np.ndarray) -> np.ndarray:
        """Text-tower embeddings ``[n, visual_dim]`` (unit rows) of sentence embeddings ``e`` ``[n, text_dim]``."""
        t = self._phi(e) + self.gap * self.offset[None, :]
        return np.asarray(t / np.linalg.norm(t, axis=1, keepdims=True), dtype=np.float32)

    def save(self, path: Path, meta: dict[str, Any]) -> None:
        """Write the parameters as safetensors (``weight``, ``offset``) with gain, gap and ``meta`` as metadata."""
        from safetensors.numpy import save

        # one metadata key only: safetensors writes metadata in hash-map order, so several keys would break byte-identity
        md = {"tower": json.dumps({"gain": self.gain, "gap": self.gap, "meta": meta}, sort_keys=True)}
        data = save({"weight": self.weight, "offset": self.offset}, metadata=md)
        path.parent.mkdir(parents=True, exist_ok=True)
        from frame_retrieval._io import temp_file_for

        fd, tmp = temp_file_for(path)  # mode from the umask, as open() would
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: Path) -> tuple[VisualProjection, dict[str, Any]]:
        """Read a projection written by :meth:`save`; returns it and its ``meta``."""
        from safetensors import safe_open

        with safe_open(str(path), framework="numpy") as f:
            md = f.metadata() or {}
            w = f.get_tensor("weight")
            off = f.get_tensor("offset")
        if "tower" not in md:
            raise ValueError(f"'{path}' is not a text-tower file of the embedded world (no 'tower' metadata). Rebuild the world.")
        doc = json.loads(md["tower"])
        return cls(w, off, float(doc["gain"]), float(doc["gap"])), dict(doc["meta"])


class VisualTextTower:
    """Text into the simulated visual space: ``encode(texts) -> [n, dim]`` unit rows (a ``TextEncoder``).

    Attributes:
        name: ``"frame-world-text-tower:<world seed>:<sentence encoder name>"``.
        dim: the visual dimension (1152 by default).
    """

    def __init__(self, projection: VisualProjection, encoder: Any, seed: int) -> None:
        self.projection = projection
        self.encoder = encoder
        self.dim = projection.dim
        self.name = f"frame-world-text-tower:{seed}:{encoder.name}"

    def encode(self, texts: Sequence[str], batch_size: int = 128, progress: bool = False) -> np.ndarray:
        """Encode ``texts`` into ``[n_texts, dim]`` float32 unit rows in the simulated visual space."""
        items = list(texts) if not isinstance(texts, str) else None
        if items is None:
            raise ValueError("encode() takes a sequence of texts, got a single string; wrap it in a list: encode([text]).")
        if not items:
            return np.zeros((0, self.dim), dtype=np.float32)
        e = self.encoder.encode(items, batch_size=batch_size, progress=progress)
        return self.projection.text(np.asarray(e, dtype=np.float32))

    def __repr__(self) -> str:
        return f"VisualTextTower(dim={self.dim}, name={self.name!r})"

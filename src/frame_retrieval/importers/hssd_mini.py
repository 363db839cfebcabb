"""Import hssd-mini: real HSSD houses (``scenes/*.json``) with real one-sentence asset captions.

Each house becomes one text-only scene memory. What comes from where (see docs/real-data.md):

- objects: every detection except building structure (:data:`BUILDING_STRUCTURE`);
- category: the detection's ``label`` (HSSD ``main_category``; raw product names stay out of vocabulary unless the
  synonym table in :mod:`frame_retrieval.attributes` maps them), super category from the vocabulary map;
- size_*: from ``size_xyz`` (z up) with the same rules as every other source;
- materials: three-valued, from the product name (second entry of ``labels``) only, never from the captions;
- caption: ``asset_captions[id.split("@")[0]]``; objects without one keep ``""`` (counted in the summary);
- arrays: ``"text"`` = the configured text encoder on the caption. No visual embeddings.
"""

from __future__ import annotations

import json
import logging
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval import attributes as attr_rules
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.vocab import FAMILIES, FAMILY_OF, MIN_POSITIVES

log = logging.getLogger(__name__)

#: Detection labels that are building structure, not objects (compared lower-case). Ids ``wall_NNN`` are walls too.
BUILDING_STRUCTURE: frozenset[str] = frozenset({"wall", "window", "door", "balcony", "staircase", "stairs"})

SOURCE_NAME = "hssd-mini"
_SHORT_CUT = re.compile(r"\s+(?:with|featuring|in a|in an|that|for)\s+|[,.;:]")


def is_structure(detection: dict[str, Any]) -> bool:
    """True for walls, windows, doors, balconies and stairs."""
    label = str(detection.get("label", "")).strip().lower()
    return label in BUILDING_STRUCTURE or str(detection.get("id", "")).startswith("wall_")


def short_caption(caption: str) -> str:
    """The head phrase of a one-sentence caption: the text before the first ``with``/comma/period.

    >>> short_caption("Modern coffee table with a grey marble top and a black base.")
    'Modern coffee table'
    """
    head = _SHORT_CUT.split(caption.strip(), maxsplit=1)[0].strip()
    return head or caption.strip()


def asset_key(detection_id: str) -> str:
    """The asset key of a detection id: the part before ``'@'``."""
    return detection_id.split("@", 1)[0]


@dataclass
class ImportSummary:
    """What an import produced, per house and overall."""

    objects_per_house: dict[str, int] = field(default_factory=dict)
    skipped_structure: int = 0
    captions_found: int = 0
    captions_missing: int = 0
    in_vocabulary: int = 0
    labelled_share: dict[str, float] = field(default_factory=dict)  # family -> share of (object, attribute) known
    positives: dict[str, int] = field(default_factory=dict)
    too_few_positives: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "objects_per_house": self.objects_per_house,
            "objects": sum(self.objects_per_house.values()),
            "skipped_structure": self.skipped_structure,
            "captions_found": self.captions_found,
            "captions_missing": self.captions_missing,
            "in_vocabulary": self.in_vocabulary,
            "labelled_share": self.labelled_share,
            "positives": self.positives,
            "too_few_positives": self.too_few_positives,
        }


def object_from_detection(det: dict[str, Any], captions: dict[str, str]) -> ObjectNode:
    """One :class:`ObjectNode` from an hssd-mini detection (labels from :mod:`frame_retrieval.attributes`)."""
    for key in ("id", "label", "center_xyz", "size_xyz"):
        if key not in det:
            raise ValueError(f"Detection {det.get('id', '?')!r} has no {key!r} field; is this an hssd-mini scene file?")
    label = str(det["label"])
    names = det.get("labels") or []
    product = str(names[1]) if len(names) > 1 else ""
    sx, sy, sz = (float(v) for v in det["size_xyz"])
    labels: dict[str, bool] = {}
    fine = attr_rules.fine_category(label)
    sup = attr_rules.super_category(label, fine)
    for a in FAMILIES["fine_category"]:
        labels[a] = a == fine
    for a in FAMILIES["super_category"]:
        labels[a] = a == sup
    # size_xyz is (x, y, z) with z up -> (width, depth, height); width is the larger horizontal extent.
    labels.update(attr_rules.size_labels((max(sx, sy), min(sx, sy), sz)))
    labels.update(attr_rules.material_from_product_name(product))
    caption = captions.get(asset_key(str(det["id"])), "")
    return ObjectNode(
        object_id=str(det["id"]),
        asset_id=asset_key(str(det["id"])),
        category=label,
        labels=labels,
        center=tuple(float(v) for v in det["center_xyz"]),  # type: ignore[arg-type]
        size=(sx, sy, sz),
        room=None,
        caption=caption,
        short_caption=short_caption(caption) if caption else "",
        extra={"product_name": product} if product else {},
    )


def read_scene_file(path: Path, captions: dict[str, str]) -> tuple[Scene, int]:
    """Parse one hssd-mini scene file into a Scene without arrays; returns (scene, n_structure_skipped)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"Cannot read hssd-mini scene {path}: {exc}") from exc
    if not isinstance(data, dict) or "detections" not in data:
        raise ValueError(f"{path} is not an hssd-mini scene file (no 'detections' list).")
    scene_id = str(data.get("scene_id") or path.stem)
    objects: list[ObjectNode] = []
    skipped = 0
    seen: set[str] = set()
    for det in data["detections"]:
        if is_structure(det):
            skipped += 1
            continue
        node = object_from_detection(det, captions)
        if node.object_id in seen:
            raise ValueError(f"{path}: duplicate detection id {node.object_id!r}.")
        seen.add(node.object_id)
        objects.append(node)
    meta = {"source": SOURCE_NAME, "dataset": data.get("dataset", "hssd-hab"), "synthetic": False, "text_only": True}
    return Scene(scene_id=scene_id, objects=objects, meta=meta), skipped


def import_hssd_mini(
    scenes_dir: Path,
    captions_file: Path,
    out: Path,
    text_encoder: str | None = None,
    scene_ids: Sequence[str] | None = None,
    progress: bool = False,
) -> ImportSummary:
    """Import hssd-mini houses into a memory root at ``out``; returns the summary.

    Args:
        scenes_dir: folder of ``<scene>.json`` files.
        captions_file: JSON object asset key -> caption.
        out: memory root to create.
        text_encoder: encoder spec for :func:`frame_retrieval.encoders.load_text_encoder` (None = bundled MiniLM).
        scene_ids: import only these houses (default: all files in ``scenes_dir``).
    """
    from frame_retrieval.encoders import load_text_encoder
    from frame_retrieval.memory.store import MemoryStore

    scenes_dir, captions_file = Path(scenes_dir), Path(captions_file)
    if not scenes_dir.is_dir():
        raise FileNotFoundError(f"Scenes folder {scenes_dir} does not exist; pass the hssd-mini 'scenes' folder.")
    try:
        captions = json.loads(captions_file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"Cannot read captions file {captions_file}: {exc}") from exc
    if not isinstance(captions, dict):
        raise ValueError(f"{captions_file} must hold one JSON object mapping asset key -> caption.")
    files = sorted(scenes_dir.glob("*.json"))
    if scene_ids is not None:
        wanted = set(scene_ids)
        files = [f for f in files if f.stem in wanted]
        missing = wanted - {f.stem for f in files}
        if missing:
            raise FileNotFoundError(f"No scene file for {sorted(missing)} in {scenes_dir}.")
    if not files:
        raise FileNotFoundError(f"No *.json scene files in {scenes_dir}.")

    encoder = load_text_encoder(text_encoder)
    store = MemoryStore.create(
        out,
        meta={"source": SOURCE_NAME, "synthetic": False, "text_only": True, "text_encoder": encoder.name},
    )
    summary = ImportSummary()
    known: Counter[str] = Counter()
    total_cells: Counter[str] = Counter()
    pos: Counter[str] = Counter()
    for path in files:
        scene, skipped = read_scene_file(path, captions)
        summary.skipped_structure += skipped
        texts = [o.caption for o in scene.objects]
        emb = encoder.encode(texts, progress=progress) if texts else np.zeros((0, encoder.dim), np.float32)
        scene.arrays["text"] = np.asarray(emb, dtype=np.float32)
        scene.meta["text_encoder"] = encoder.name
        store.save(scene)
        summary.objects_per_house[scene.scene_id] = scene.n_objects
        for o in scene.objects:
            if o.caption:
                summary.captions_found += 1
            else:
                summary.captions_missing += 1
            if attr_rules.fine_category(o.category) is not None:
                summary.in_vocabulary += 1
            for a, v in o.labels.items():
                known[FAMILY_OF[a]] += 1
                pos[a] += int(v)
            for fam, attrs in FAMILIES.items():
                total_cells[fam] += len(attrs)
    summary.labelled_share = {fam: known[fam] / total_cells[fam] if total_cells[fam] else 0.0 for fam in FAMILIES}
    summary.positives = {a: pos[a] for fam in FAMILIES.values() for a in fam}
    summary.too_few_positives = [a for a, n in summary.positives.items() if n < MIN_POSITIVES]
    return summary

"""Import hssd-mini: real HSSD houses (``scenes/*.json``) with real one-sentence asset captions.

Each house becomes one text-only scene memory. What comes from where (docs/real-data.md):

- objects: every detection except building structure (:data:`BUILDING_STRUCTURE`, ids ``wall_NNN``);
- category: the detection's ``label`` (HSSD ``main_category``; raw product names stay out of vocabulary unless the
  synonym table in :mod:`frame_retrieval.attributes` maps them), super category from the vocabulary map;
- size_*: from ``size_xyz`` (z up) with the same rules as every other source
  (:func:`frame_retrieval.attributes.label_hssd_detection`);
- materials: three-valued, from the product name (second entry of ``labels``) only, never from the captions;
- caption: ``captions[id.split("@")[0]]``; a ``<hash>_part_<N>`` key with no caption of its own takes the caption
  of its base asset ``<hash>`` (``part_captions=True``, the default, counted separately); objects with neither keep
  ``""`` (counted in the summary);
- asset id: the key before ``'@'`` with any ``_part_<N>`` suffix removed (parts of one product are one asset for
  the asset-disjoint training pool: they share the product and the caption);
- arrays: ``"text"`` ``[n_objects, d]`` = the configured text encoder on the caption. No visual embeddings.
"""

from __future__ import annotations

import logging
import re
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval import attributes as attr_rules
from frame_retrieval.importers._stats import LabelCounts
from frame_retrieval.memory.model import ObjectNode, Scene
from frame_retrieval.vocab import MIN_POSITIVES

log = logging.getLogger(__name__)

#: Detection labels that are building structure, not objects (compared lower-case). Ids ``wall_NNN`` are walls too.
BUILDING_STRUCTURE: frozenset[str] = frozenset({"wall", "window", "door", "balcony", "staircase", "stairs"})
#: Detection ids whose key (before "@") has this form are walls whatever their label.
WALL_ID = re.compile(r"^wall_\d+$")
#: Asset keys of a part of a multi-part asset: ``<base>_part_<N>``.
PART_KEY = re.compile(r"^(?P<base>.+)_part_\d+$")

SOURCE_NAME = "hssd-mini"
#: Where a short caption is cut: a clause word, a semicolon/colon, or a sentence-ending period.
_SHORT_CUT = re.compile(r"\s+(?:with|featuring|that|which|for|in a|in an|and a|and an)\s+|[;:]|\.(?:\s|$)")
_SHORT_MIN_WORDS_BEFORE_COMMA = 3


def is_structure(detection: Mapping[str, Any]) -> bool:
    """True for walls, windows, doors, balconies and stairs (by label, or a ``wall_NNN`` id)."""
    label = str(detection.get("label", "")).strip().lower()
    return label in BUILDING_STRUCTURE or bool(WALL_ID.match(asset_key(str(detection.get("id", "")))))


def short_caption(caption: str) -> str:
    """The head phrase of a one-sentence caption.

    Cut at the first clause word (``with``, ``featuring``, ``that``, ``for``, ...), semicolon, colon or
    sentence-ending period; a comma also cuts when at least three words precede it. Falls back to the whole
    caption (without its final period) when the cut would leave nothing.

    >>> short_caption("Modern coffee table with a grey marble top and a black base.")
    'Modern coffee table'
    >>> short_caption("Antique tealight holder, 9.5cm tall.")
    'Antique tealight holder'
    """
    text = caption.strip()
    head = _SHORT_CUT.split(text, maxsplit=1)[0].strip()
    if "," in head:
        before = head.split(",", 1)[0].strip()
        if len(before.split()) >= _SHORT_MIN_WORDS_BEFORE_COMMA:
            head = before
    head = head.rstrip(" ,.")
    return head or text.rstrip(".").strip()


def asset_key(detection_id: str) -> str:
    """The caption key of a detection id: the part before ``'@'``."""
    return detection_id.split("@", 1)[0]


def base_asset(key: str) -> str:
    """The asset a caption key belongs to: ``<hash>_part_<N>`` -> ``<hash>``; any other key is itself."""
    m = PART_KEY.match(key)
    return m.group("base") if m else key


def lookup_caption(key: str, captions: Mapping[str, str], part_captions: bool = True) -> tuple[str, str]:
    """(caption, how) for a caption key; ``how`` is ``"exact"``, ``"part_base"`` or ``"missing"``."""
    cap = captions.get(key)
    if isinstance(cap, str) and cap.strip():
        return cap.strip(), "exact"
    if part_captions:
        base = base_asset(key)
        cap = captions.get(base) if base != key else None
        if isinstance(cap, str) and cap.strip():
            return cap.strip(), "part_base"
    return "", "missing"


@dataclass
class ImportSummary:
    """What an import produced, per house and overall.

    Attributes:
        objects_per_house: house id -> objects kept.
        structure_per_house: house id -> structure detections dropped.
        captions: ``{"exact": n, "part_base": n, "missing": n}`` objects by caption source.
        in_vocabulary: objects with a vocabulary fine category.
        with_super: objects with a vocabulary super category.
        with_product_material: objects whose product name names a material (mat_* known).
        labelled_share: family -> share of (object, attribute) cells that are known (not unknown).
        positives: attribute -> known positive objects (all houses).
        too_few_positives: attributes with fewer than ``MIN_POSITIVES`` positives over all houses (a fold's
            training pool has fewer still; the k-fold protocol applies the rule per fold).
        text_encoder: the encoder id.
        out: the memory root written.
    """

    objects_per_house: dict[str, int] = field(default_factory=dict)
    structure_per_house: dict[str, int] = field(default_factory=dict)
    captions: dict[str, int] = field(default_factory=lambda: {"exact": 0, "part_base": 0, "missing": 0})
    in_vocabulary: int = 0
    with_super: int = 0
    with_product_material: int = 0
    labelled_share: dict[str, float] = field(default_factory=dict)
    positives: dict[str, int] = field(default_factory=dict)
    too_few_positives: list[str] = field(default_factory=list)
    text_encoder: str = ""
    out: str = ""

    @property
    def n_objects(self) -> int:
        return sum(self.objects_per_house.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (the ``--json`` output of ``frame import hssd-mini``)."""
        return {
            "out": self.out,
            "text_encoder": self.text_encoder,
            "houses": len(self.objects_per_house),
            "objects": self.n_objects,
            "objects_per_house": self.objects_per_house,
            "structure_dropped": sum(self.structure_per_house.values()),
            "structure_per_house": self.structure_per_house,
            "captions": dict(self.captions),
            "in_vocabulary": self.in_vocabulary,
            "with_super_category": self.with_super,
            "with_product_material": self.with_product_material,
            "labelled_share": self.labelled_share,
            "positives": self.positives,
            "min_positives": MIN_POSITIVES,
            "too_few_positives": self.too_few_positives,
        }

    def render(self) -> str:
        """The human-readable summary ``frame import hssd-mini`` prints."""
        n = self.n_objects or 1
        lines = [f"Imported {len(self.objects_per_house)} houses, {self.n_objects} objects into {self.out} "
                 f"(text encoder {self.text_encoder}).", "", "Objects per house (structure dropped):"]
        for h, k in self.objects_per_house.items():
            lines.append(f"  {h}: {k} ({self.structure_per_house.get(h, 0)})")
        c = self.captions
        lines += [
            "",
            f"Captions: {c['exact'] + c['part_base']} found ({c['exact']} exact, {c['part_base']} from the base asset "
            f"of a _part_N), {c['missing']} missing ({100 * c['missing'] / n:.1f}%).",
            f"Vocabulary category: {self.in_vocabulary} objects ({100 * self.in_vocabulary / n:.1f}%); super category: "
            f"{self.with_super} ({100 * self.with_super / n:.1f}%); material named by the product name: "
            f"{self.with_product_material} ({100 * self.with_product_material / n:.1f}%).",
            "",
            "Labelled share per family (known cells / all cells):",
        ]
        for fam, share in self.labelled_share.items():
            lines.append(f"  {fam}: {100 * share:.1f}%")
        lines += ["", f"Attributes with fewer than {MIN_POSITIVES} positives over all houses "
                      f"({len(self.too_few_positives)}):"]
        lines.append("  " + (", ".join(f"{a} ({self.positives[a]})" for a in self.too_few_positives) or "none"))
        return "\n".join(lines)


def object_from_detection(det: Mapping[str, Any], captions: Mapping[str, str], part_captions: bool = True
                          ) -> tuple[ObjectNode, str]:
    """One :class:`ObjectNode` from an hssd-mini detection, and how its caption was found.

    Labels come from :func:`frame_retrieval.attributes.label_hssd_detection` (categories, sizes, three-valued
    materials from the product name); nothing is read from the caption.
    """
    for key in ("id", "label", "center_xyz", "size_xyz"):
        if key not in det:
            raise ValueError(
                f"Detection {det.get('id', '?')!r} has no {key!r} field; an hssd-mini detection needs id, label, "
                "center_xyz and size_xyz. Is this an hssd-mini scene file?"
            )
    det_id = str(det["id"])
    key = asset_key(det_id)
    labels = attr_rules.label_hssd_detection(det)
    product = attr_rules.hssd_product_name(det) or ""
    caption, how = lookup_caption(key, captions, part_captions)
    size = tuple(float(v) for v in det["size_xyz"])
    center = tuple(float(v) for v in det["center_xyz"])
    extra: dict[str, Any] = {"caption_key": key}
    if product:
        extra["product_name"] = product
    if how != "exact":
        extra["caption_source"] = how
    node = ObjectNode(
        object_id=det_id,
        asset_id=base_asset(key),
        category=str(det["label"]),
        labels=labels,
        center=center,  # type: ignore[arg-type]
        size=size,  # type: ignore[arg-type]
        room=None,
        caption=caption,
        short_caption=short_caption(caption) if caption else "",
        extra=extra,
    )
    return node, how


def read_scene_file(path: Path, captions: Mapping[str, str], part_captions: bool = True
                    ) -> tuple[Scene, int, Counter[str]]:
    """Parse one hssd-mini scene file into a Scene without arrays.

    Returns:
        (scene, structure detections dropped, caption sources ``{"exact"|"part_base"|"missing": n}``).
    """
    from frame_retrieval.importers.plain_json import read_json_file

    data = read_json_file(path, "hssd-mini scene file", fix="pass the hssd-mini 'scenes' folder (UTF-8 JSON files)")
    if not isinstance(data, dict) or not isinstance(data.get("detections"), list):
        raise ValueError(f"{path} is not an hssd-mini scene file (no 'detections' list).")
    scene_id = str(data.get("scene_id") or Path(path).stem)
    objects: list[ObjectNode] = []
    skipped = 0
    how: Counter[str] = Counter()
    seen: set[str] = set()
    for det in data["detections"]:
        if is_structure(det):
            skipped += 1
            continue
        node, src = object_from_detection(det, captions, part_captions)
        if node.object_id in seen:
            raise ValueError(f"{path}: duplicate detection id {node.object_id!r}; detection ids must be unique.")
        seen.add(node.object_id)
        objects.append(node)
        how[src] += 1
    meta = {"source": SOURCE_NAME, "dataset": str(data.get("dataset", "hssd-hab")), "synthetic": False,
            "text_only": True}
    return Scene(scene_id=scene_id, objects=objects, meta=meta), skipped, how


def load_captions(captions_file: Path) -> dict[str, str]:
    """The captions file: one JSON object asset key -> sentence."""
    from frame_retrieval.importers.plain_json import read_json_file

    captions = read_json_file(captions_file, "captions file", fix="pass hssd-mini/asset_captions.json")
    if not isinstance(captions, dict):
        raise ValueError(f"{captions_file} must hold one JSON object mapping asset key -> caption.")
    return {str(k): str(v) for k, v in captions.items() if isinstance(v, str)}


def import_hssd_mini(
    scenes_dir: str | Path,
    captions_file: str | Path,
    out: str | Path,
    text_encoder: str | None = None,
    scene_ids: Sequence[str] | None = None,
    force: bool = False,
    part_captions: bool = True,
    progress: bool = False,
) -> ImportSummary:
    """Import hssd-mini houses into a memory root at ``out``; returns the summary.

    The memory is written by :func:`frame_retrieval.memory.db.write_scenes` in one transaction, so a failed or
    killed import leaves any previous memory at ``out`` as it was.

    Args:
        scenes_dir: folder of ``<scene>.json`` files.
        captions_file: JSON object asset key -> caption.
        out: a folder (the memory is ``<folder>/memory.db``), an SQLite file or a ``postgresql://`` URL; must hold no
            memory unless ``force`` (which replaces that memory).
        text_encoder: encoder spec for :func:`frame_retrieval.encoders.load_text_encoder` (None = bundled MiniLM).
        scene_ids: import only these houses (default: all files in ``scenes_dir``).
        force: replace an existing memory at ``out``.
        part_captions: give a ``<hash>_part_<N>`` object its base asset's caption when it has none of its own.
        progress: progress bars (on a terminal).
    """
    from frame_retrieval.encoders import load_text_encoder
    from frame_retrieval.memory.db import check_write_target, write_scenes

    scenes_dir, captions_file = Path(scenes_dir), Path(captions_file)
    if not scenes_dir.is_dir():
        raise FileNotFoundError(f"Scenes folder {scenes_dir} does not exist; pass the hssd-mini 'scenes' folder.")
    check_write_target(out, force=force, can_append=False)  # hssd-mini has no --append
    captions = load_captions(captions_file)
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
    summary = ImportSummary(text_encoder=encoder.name, out=str(out))
    counts = LabelCounts()
    meta = {"source": SOURCE_NAME, "synthetic": False, "text_only": True, "text_encoder": encoder.name,
            "part_captions": part_captions}

    def scenes() -> Iterator[Scene]:
        from frame_retrieval._progress import progress_iter

        for path in progress_iter(files, "import hssd-mini: houses", "house", enabled=progress, leave=True):
            scene, skipped, how = read_scene_file(path, captions, part_captions)
            texts = [o.caption for o in scene.objects]
            emb = encoder.encode(texts, progress=progress) if texts else np.zeros((0, encoder.dim), np.float32)
            scene.arrays["text"] = np.asarray(emb, dtype=np.float32).reshape(len(texts), -1)
            scene.meta["text_encoder"] = encoder.name
            summary.objects_per_house[scene.scene_id] = scene.n_objects
            summary.structure_per_house[scene.scene_id] = skipped
            for k, v in how.items():
                summary.captions[k] = summary.captions.get(k, 0) + v
            counts.add(scene.objects)
            yield scene

    summary.out = write_scenes(out, meta, scenes(), force=force)
    summary.in_vocabulary = counts.in_vocabulary
    summary.with_super = counts.with_super
    summary.with_product_material = counts.with_material
    summary.labelled_share = counts.labelled_share()
    summary.positives = counts.positives()
    summary.too_few_positives = [a for a, n in summary.positives.items() if n < MIN_POSITIVES]
    log.info("imported %d houses, %d objects into %s", len(summary.objects_per_house), summary.n_objects, out)
    return summary


__all__ = [
    "BUILDING_STRUCTURE",
    "SOURCE_NAME",
    "ImportSummary",
    "asset_key",
    "base_asset",
    "import_hssd_mini",
    "is_structure",
    "load_captions",
    "lookup_caption",
    "object_from_detection",
    "read_scene_file",
    "short_caption",
]

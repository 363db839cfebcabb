"""Import your own scene graphs from plain JSON (``frame import json``); the format is in ``docs/importers.md``.

A file holds ``{"scenes": [scene, ...]}``; a ``.jsonl`` file holds one scene object per line; a folder holds one
``*.json`` file per scene (each a scene object or a ``{"scenes": [...]}`` document). Everything is validated
strictly before anything is written; every problem is reported with its place
(``scenes[0] (scene_id 'flat_1').objects[2] (object_id 'lamp').size``), what is wrong and how to fix it.

What comes from where:

- labels: an object's explicit ``labels`` win attribute by attribute; every other attribute the metadata decides is
  derived with the project's rules (:func:`frame_retrieval.attributes.label_asset`): fine and super category from
  ``category`` (or from an explicit positive ``cat_*``), the six ``size_*`` from ``size`` (z up; width = the larger
  horizontal extent), ``mat_*`` from ``materials`` (names of the object's material parts). Never from captions.
- arrays: ``"text"`` ``[n_objects, d_text]`` = the text encoder on each object's ``caption`` (or its
  ``short_caption`` when it has no caption), written when any object of the import has one; ``"visual"``
  ``[n_objects, d_vis]`` from the objects' ``visual`` lists, written when every object of every scene gives one of
  the same length (some but not all is an error).
- ``asset_id`` defaults to ``"<scene_id>:<object_id>"`` (every object its own asset for the asset-disjoint split).

The shared :class:`ImportReport` and :func:`write_memory` are also used by the ConceptGraphs importer.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frame_retrieval import attributes as attr_rules
from frame_retrieval.importers._stats import LabelCounts
from frame_retrieval.limits import InputLimitError, InputLimits, check_json_depth, describe_unicode_error
from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.vocab import ATTRIBUTE_INDEX, FINE_CATEGORIES, check_attribute

log = logging.getLogger(__name__)

SOURCE_NAME = "plain-json"
#: At most this many problems are listed in one :class:`SceneGraphFormatError`.
MAX_ERRORS = 20

TOP_FIELDS: tuple[str, ...] = ("scenes",)
SCENE_FIELDS: tuple[str, ...] = ("scene_id", "rooms", "objects", "edges", "meta")
SCENE_REQUIRED: tuple[str, ...] = ("scene_id", "objects")
ROOM_FIELDS: tuple[str, ...] = ("room_id", "room_type")
OBJECT_FIELDS: tuple[str, ...] = (
    "object_id",
    "category",
    "asset_id",
    "caption",
    "short_caption",
    "center",
    "size",
    "room",
    "materials",
    "labels",
    "visual",
    "extra",
)
OBJECT_REQUIRED: tuple[str, ...] = ("object_id", "category", "center", "size")
EDGE_FIELDS: tuple[str, ...] = ("subject", "relation", "object")

_SCENE_ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")


class SceneGraphFormatError(ValueError):
    """The scene-graph file breaks the plain-JSON format; the message lists every problem (place, what, fix)."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        shown = self.problems[:MAX_ERRORS]
        more = len(self.problems) - len(shown)
        head = f"{source}: {len(self.problems)} problem(s) in the scene-graph file (format: docs/importers.md)"
        body = "\n".join(f"  - {p}" for p in shown)
        tail = f"\n  ... and {more} more" if more > 0 else ""
        super().__init__(f"{head}:\n{body}{tail}")


# ---------------------------------------------------------------------------------------------- labels
#: Category names that say the category is not known (a map's placeholder): no ``cat_*`` / ``super_*`` label follows.
UNKNOWN_CATEGORY_NAMES = frozenset({"", "unknown", "unlabeled", "unlabelled", "none", "n/a"})


def derive_labels(
    category: str,
    size: Sequence[float] | None,
    materials: Sequence[str] | None = None,
    explicit: Mapping[str, bool] | None = None,
    asset_id: str = "object",
) -> dict[str, bool]:
    """All known labels of one object: the project's rules on its metadata, then ``explicit`` on top.

    Args:
        category: raw category label (``"armchair"``, ``"DiningTable"``, ...): fine and super category; one of
            :data:`UNKNOWN_CATEGORY_NAMES` (``"unknown"``) leaves every category label unknown. When
            ``explicit`` makes a ``cat_*`` positive, that fine category is used instead (so the other ``cat_*``
            and the super category stay consistent with it).
        size: bbox extent (x, y, z) in metres, z up (None = unknown sizes). ``size_labels`` reads
            ``(width, depth, height)`` and uses the larger horizontal extent as the width.
        materials: names of the object's material parts (``["oak wood", "steel"]``); None or [] = unknown.
        explicit: attribute -> True/False given by the user; they win over derived values.
        asset_id: used in error messages only.

    Returns:
        attribute -> True/False (a subset of ``vocab.ATTRIBUTES``, in vocabulary order); unknown ones left out.
    """
    explicit = dict(explicit or {})
    fine = next((a for a in FINE_CATEGORIES if explicit.get(a) is True), None)
    cat = fine.removeprefix("cat_") if fine is not None else category
    dims = None
    if size is not None and max(float(v) for v in size) > 0.0:
        dims = (float(size[0]), float(size[1]), float(size[2]))
    parts = tuple(attr_rules.MaterialPart(str(n)) for n in (materials or ()))
    meta = attr_rules.AssetMeta(asset_id=asset_id or "object", category=cat, dims=dims, materials=parts)
    labels = attr_rules.label_asset(meta)
    if cat.strip().lower() in UNKNOWN_CATEGORY_NAMES:  # no category known: its labels are unknown, not false
        labels = {a: v for a, v in labels.items() if not a.startswith(("cat_", "super_"))}
    labels.update(explicit)
    return {a: labels[a] for a in sorted(labels, key=ATTRIBUTE_INDEX.__getitem__)}


# ---------------------------------------------------------------------------------------------- the report
@dataclass
class ImportReport:
    """What an import of own scene graphs wrote (``frame import json`` / ``frame import conceptgraphs``).

    Attributes:
        source: ``"plain-json"`` or ``"conceptgraphs"``.
        out: the memory root written.
        objects_per_scene: scene id -> objects imported.
        captions_found / captions_missing: objects with / without a caption (or short caption).
        explicit_labels: objects that gave explicit ``labels``.
        in_vocabulary / with_super / with_material: objects with a known positive fine category, super category,
            and with any ``mat_*`` known.
        labelled_share: family -> share of (object, attribute) cells that are known.
        positives: attribute -> known positive objects.
        arrays: array name -> ``[n_objects over all scenes, d]`` written.
        text_encoder: the encoder id (None when no text array was written).
        skipped: reason -> objects dropped (e.g. ConceptGraphs objects without geometry).
        missing: field -> objects that lacked it (ConceptGraphs keys).
        notes: free remarks (why an array was not written, placeholders used, ...).
    """

    source: str
    out: str = ""
    objects_per_scene: dict[str, int] = field(default_factory=dict)
    captions_found: int = 0
    captions_missing: int = 0
    explicit_labels: int = 0
    in_vocabulary: int = 0
    with_super: int = 0
    with_material: int = 0
    labelled_share: dict[str, float] = field(default_factory=dict)
    positives: dict[str, int] = field(default_factory=dict)
    arrays: dict[str, list[int]] = field(default_factory=dict)
    text_encoder: str | None = None
    skipped: dict[str, int] = field(default_factory=dict)
    missing: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def n_objects(self) -> int:
        return sum(self.objects_per_scene.values())

    def add_label_stats(self, scenes: Sequence[Scene]) -> None:
        """Fill the label counters from the imported scenes."""
        counts = LabelCounts()
        for scene in scenes:
            for o in scene.objects:
                self.captions_found += bool(o.caption or o.short_caption)
                self.captions_missing += not (o.caption or o.short_caption)
            counts.add(scene.objects)
        self.in_vocabulary += counts.in_vocabulary
        self.with_super += counts.with_super
        self.with_material += counts.with_material
        self.labelled_share = counts.labelled_share()
        self.positives = counts.positives()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (the ``--json`` output)."""
        return {
            "source": self.source,
            "out": self.out,
            "scenes": len(self.objects_per_scene),
            "objects": self.n_objects,
            "objects_per_scene": self.objects_per_scene,
            "captions": {"found": self.captions_found, "missing": self.captions_missing},
            "explicit_labels": self.explicit_labels,
            "in_vocabulary": self.in_vocabulary,
            "with_super_category": self.with_super,
            "with_material": self.with_material,
            "labelled_share": self.labelled_share,
            "positives": self.positives,
            "arrays": self.arrays,
            "text_encoder": self.text_encoder,
            "skipped": self.skipped,
            "missing": self.missing,
            "notes": self.notes,
        }

    def render(self) -> str:
        """The human-readable summary the import commands print."""
        n = self.n_objects or 1
        lines = [
            f"Imported {len(self.objects_per_scene)} scene(s), {self.n_objects} objects into {self.out} "
            f"(source {self.source}).",
            "",
            "Objects per scene:",
        ]
        lines += [f"  {sid}: {k}" for sid, k in self.objects_per_scene.items()]
        lines += [
            "",
            f"Captions: {self.captions_found} found, {self.captions_missing} missing "
            f"({100 * self.captions_missing / n:.1f}%).",
            f"Labels: {self.explicit_labels} objects with explicit labels; vocabulary category {self.in_vocabulary} "
            f"({100 * self.in_vocabulary / n:.1f}%); super category {self.with_super} "
            f"({100 * self.with_super / n:.1f}%); materials known {self.with_material} "
            f"({100 * self.with_material / n:.1f}%).",
            "",
            "Labelled share per family (known cells / all cells):",
        ]
        lines += [f"  {fam}: {100 * share:.1f}%" for fam, share in self.labelled_share.items()]
        lines += ["", "Arrays written:"]
        if self.arrays:
            for name, shape in self.arrays.items():
                enc = f" (text encoder {self.text_encoder})" if name == "text" and self.text_encoder else ""
                lines.append(f"  {name}: {shape}{enc}")
        else:
            lines.append("  none")
        if self.skipped:
            lines += ["", "Objects skipped:"] + [f"  {why}: {k}" for why, k in self.skipped.items()]
        if self.missing:
            lines += ["", "Objects lacking a field (handled as described in docs/importers.md):"]
            lines += [f"  {key}: {k}" for key, k in self.missing.items()]
        if self.notes:
            lines += ["", "Notes:"] + [f"  {note}" for note in self.notes]
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- writing
def _check_append_compatible(store: Any, scenes: Sequence[Scene], force: bool) -> None:
    clash = [s.scene_id for s in scenes if s.scene_id in store]
    if clash and not force:
        raise FileExistsError(
            f"The memory root already holds scene(s) {clash}; pass --force to replace them, or give other scene ids."
        )
    others = [sid for sid in store.scene_ids() if sid not in set(clash)]
    if not others or not scenes:
        return
    old = store.load(others[0])
    new = scenes[0]
    for name in sorted(set(old.arrays) | set(new.arrays)):
        if name.startswith("cache."):
            continue
        a, b = old.arrays.get(name), new.arrays.get(name)
        if a is None or b is None or a.shape[1] != b.shape[1]:
            have = "absent" if a is None else f"d={a.shape[1]}"
            get = "absent" if b is None else f"d={b.shape[1]}"
            raise ValueError(
                f"Cannot append: array {name!r} is {have} in existing scene {old.scene_id!r} but {get} in the "
                "new scenes; every scene of a memory needs the same arrays with the same widths. Use the same "
                "--text-encoder and embeddings as the existing scenes, or import into a new folder."
            )


def write_memory(
    scenes: Sequence[Scene],
    out: str | Path,
    report: ImportReport,
    memory_meta: Mapping[str, Any],
    *,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    progress: bool = False,
) -> ImportReport:
    """Add the ``"text"`` array (when any object has a caption) and write ``scenes`` into a database memory.

    The memory is written by :func:`frame_retrieval.memory.db.write_scenes` in one transaction: a failed or killed
    import leaves any previous memory at ``out`` as it was. ``force`` replaces the memory there (old and new never
    both missing); ``append`` adds the scenes to it (created when absent; ``force`` then replaces scenes with the
    same id), and two processes appending at once both keep every scene.

    Args:
        scenes: the scenes (arrays other than ``"text"`` already set), in import order.
        out: a folder (the memory is ``<folder>/memory.db``), an SQLite file or a ``postgresql://`` URL.
        report: filled in place (objects per scene, arrays, label stats) and returned.
        memory_meta: the memory root's metadata (when it is created).
        text_encoder: spec for :func:`frame_retrieval.encoders.load_text_encoder` (None = bundled MiniLM); only
            loaded when some object has a caption.
    """
    from frame_retrieval.memory.db import check_write_target, write_scenes

    check_write_target(out, force=force, append=append)
    texts_per_scene = [[o.caption or o.short_caption for o in s.objects] for s in scenes]
    if any(t for texts in texts_per_scene for t in texts):
        from frame_retrieval.encoders import load_text_encoder

        encoder = load_text_encoder(text_encoder)
        report.text_encoder = encoder.name
        for scene, texts in zip(scenes, texts_per_scene, strict=True):
            emb = encoder.encode(texts, progress=progress) if texts else np.zeros((0, encoder.dim), np.float32)
            scene.arrays["text"] = np.asarray(emb, dtype=np.float32).reshape(len(texts), encoder.dim)
            scene.meta["text_encoder"] = encoder.name
    else:
        report.notes.append(
            "no object has a caption, so no 'text' array was written (the text encoder was not loaded)."
        )
    for scene in scenes:
        scene.meta.setdefault("text_only", "visual" not in scene.arrays)
    meta = {**dict(memory_meta), "text_encoder": report.text_encoder}

    where = write_scenes(
        out,
        meta,
        scenes,
        force=force,
        append=append,
        progress=progress,
        check_append=lambda store, new: _check_append_compatible(store, new, force),
    )
    report.out = where
    for scene in scenes:
        report.objects_per_scene[scene.scene_id] = scene.n_objects
        for name, arr in scene.arrays.items():
            shape = report.arrays.setdefault(name, [0, int(arr.shape[1])])
            shape[0] += int(arr.shape[0])
    report.add_label_stats(scenes)
    log.info("imported %d scenes, %d objects into %s", len(scenes), report.n_objects, out)
    return report


def write_import(
    scenes: Sequence[Scene],
    out: str | Path,
    report: ImportReport,
    source: str,
    *,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    progress: bool = False,
    **meta: Any,
) -> ImportReport:
    """:func:`write_memory` with an importer's memory metadata: ``{"source": source, "synthetic": False, **meta}``.

    The last step of every ``import_*`` function (``meta`` e.g. ``file=`` or ``dataset=``, the input's name).
    """
    memory_meta = {"source": source, "synthetic": False, **meta}
    return write_memory(
        scenes, out, report, memory_meta, text_encoder=text_encoder, force=force, append=append, progress=progress
    )


# ---------------------------------------------------------------------------------------------- reading + checks
def _reject_constant(name: str) -> Any:
    raise ValueError(f"JSON constant {name} (NaN/Infinity are not allowed; use finite numbers)")


class InputFileError(ValueError):
    """An input file cannot be read as UTF-8 JSON within the limits; ``problem`` and ``fix`` say why and what to do."""

    def __init__(self, path: Path, problem: str, fix: str) -> None:
        super().__init__(f"{path}: {problem}. Fix: {fix}")
        self.problem, self.fix = problem, fix


def read_text_file(path: str | Path, what: str, limits: InputLimits | None = None) -> str:
    """The UTF-8 text of an input file, refused when it is a folder, unreadable, not UTF-8 or over ``max_input_bytes``.

    Raises:
        FileNotFoundError: no such file.
        InputFileError: any other problem, naming the file, what is wrong and the fix.
    """
    p = Path(path)
    limits = limits or InputLimits.from_env()
    if p.is_dir():
        raise InputFileError(p, f"the {what} is a folder", f"give the path of a {what} (a file)")
    if not p.exists():
        raise FileNotFoundError(f"{p}: the {what} does not exist; check the path.")
    try:
        size = p.stat().st_size
        if size > limits.max_input_bytes:
            # the refusal already ends with how to raise the limit: no second ". Fix: ..." after its full stop
            raise InputFileError(
                p,
                str(limits.refuse("max_input_bytes", f"the {what} is too large", size)).rstrip("."),
                "split the input into several files, or raise the limit as said",
            )
        raw = p.read_bytes()
    except PermissionError:
        raise InputFileError(
            p,
            f"the {what} cannot be read (permission denied)",
            "make it readable (chmod u+r) or copy it somewhere readable",
        ) from None
    except OSError as exc:
        raise InputFileError(p, f"the {what} cannot be read ({exc.strerror or exc})", "check the path") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            p,
            f"the {what} is not UTF-8 text: {describe_unicode_error(exc)}",
            "save the file as UTF-8 (JSON files are UTF-8)",
        ) from None


def read_json_file(path: str | Path, what: str, limits: InputLimits | None = None, *, fix: str) -> Any:
    """Read a JSON input file within ``limits`` (size, UTF-8, nesting depth, no NaN/Infinity); ``fix`` ends messages.

    Raises:
        FileNotFoundError: no such file.
        InputFileError: the file is unreadable, too large, not UTF-8, nested too deep or not valid JSON.
    """
    p = Path(path)
    limits = limits or InputLimits.from_env()
    text = read_text_file(p, what, limits)
    try:
        check_json_depth(text, f"the {what}", limits)
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise InputFileError(
            p, f"the {what} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", fix
        ) from None
    except (InputLimitError, ValueError, RecursionError) as exc:
        raise InputFileError(p, str(exc).rstrip(".") if str(exc) else "nested too deep", fix) from None


def _parse_json(text: str, where: str, limits: InputLimits | None = None) -> Any:
    try:
        check_json_depth(text, "the document", limits)
    except InputLimitError as exc:
        raise SceneGraphFormatError(where, [str(exc)]) from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:  # pragma: no cover - the depth check above comes first
        raise SceneGraphFormatError(where, ["nested too deep to parse. Fix: flatten the document"]) from None
    except json.JSONDecodeError as exc:
        raise SceneGraphFormatError(
            where, [f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}. Fix: correct the JSON syntax"]
        ) from None
    except ValueError as exc:
        raise SceneGraphFormatError(where, [f"{exc}. Fix: replace NaN/Infinity by finite numbers"]) from None


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_finite(x: int | float) -> bool:
    """False for NaN/inf and for integers beyond the float range (``10**400``), which ``math.isfinite`` cannot take."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


class _Checker:
    """Collects problems while turning scene documents into :class:`Scene` s."""

    def __init__(self, limits: InputLimits | None = None) -> None:
        self.problems: list[str] = []
        self.explicit_labels = 0
        self.limits = limits or InputLimits.from_env()

    def err(self, where: str, what: str, fix: str) -> None:
        self.problems.append(f"{where}: {what}. Fix: {fix}")

    def fields(self, d: Any, allowed: tuple[str, ...], required: tuple[str, ...], where: str, kind: str) -> bool:
        if not isinstance(d, dict):
            self.err(
                where,
                f"a {kind} must be a JSON object, got {type(d).__name__}",
                f"write it as {{...}} with "
                f"the fields {list(required)} (optional: {[f for f in allowed if f not in required]})",
            )
            return False
        ok = True
        for f in d:
            if f not in allowed:
                close = difflib.get_close_matches(str(f), allowed, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                self.err(
                    where,
                    f"unknown field {f!r}{hint}",
                    f"{'an' if kind[0] in 'aeiou' else 'a'} {kind} may only have the fields {list(allowed)}"
                    + ("; put free-form data in 'extra'" if kind == "object" else ""),
                )
                ok = False
        for f in required:
            if f not in d:
                self.err(where, f"missing required field {f!r}", f"every {kind} needs {list(required)}")
                ok = False
        return ok

    def string(self, v: Any, where: str, *, nonempty: bool = True) -> str | None:
        if not isinstance(v, str):
            self.err(where, f"must be a string, got {type(v).__name__} {v!r}", "write it as a JSON string")
            return None
        if nonempty and not v.strip():
            self.err(where, "must be a non-empty string", "give it a value")
            return None
        return v

    def vec3(self, v: Any, where: str, *, size: bool) -> tuple[float, float, float] | None:
        what = "bbox extent (x, y, z) in metres, z up" if size else "bbox centre (x, y, z) in metres, z up"
        if not (isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v)):
            self.err(where, f"must be a list of 3 numbers, the {what}; got {v!r}", "write it as [x, y, z]")
            return None
        if not all(_is_finite(x) for x in v):
            shown = [x if not isinstance(x, int) or _is_finite(x) else f"<{len(str(abs(x)))}-digit integer>" for x in v]
            self.err(
                where, f"has a non-finite or out-of-range value {shown}", "use finite numbers in metres (within ±1e308)"
            )
            return None
        if size and any(x < 0 for x in v):
            self.err(where, f"has a negative extent {v!r}", "size is the (x, y, z) extent in metres and must be >= 0")
            return None
        if size and max(v) <= 0:
            self.err(where, f"is all zero {v!r}", "give the object's real extent in metres (at least one side > 0)")
            return None
        return (float(v[0]), float(v[1]), float(v[2]))

    def labels(self, v: Any, where: str) -> dict[str, bool] | None:
        if not isinstance(v, dict):
            self.err(
                where,
                f"must be a JSON object attribute -> true/false, got {type(v).__name__}",
                'write e.g. {"mat_wood": true, "size_tall": false}; leave unknown attributes out',
            )
            return None
        out: dict[str, bool] = {}
        for a, val in v.items():
            if a not in ATTRIBUTE_INDEX:
                try:
                    check_attribute(a)
                except ValueError as e:
                    self.err(
                        where,
                        str(e).rstrip("."),
                        "use vocabulary attribute names (frame_retrieval.vocab."
                        "ATTRIBUTES, listed in docs/importers.md) as label keys",
                    )
                continue
            if not isinstance(val, bool):
                self.err(
                    f"{where}[{a!r}]",
                    f"must be true or false, got {val!r}",
                    "write known labels as true/false and leave unknown attributes out",
                )
                continue
            out[a] = val
        return out

    def scene(self, doc: Any, where: str, seen_scenes: set[str]) -> tuple[Scene, list[list[float] | None]] | None:
        """One scene document as a :class:`Scene` and its objects' ``visual`` lists (None each where not given).

        Returns None when the document is not an object or has no usable ``scene_id``; problems go to :attr:`problems`.
        """
        sid, where = self._scene_id(doc, where, seen_scenes)
        if not self.fields(doc, SCENE_FIELDS, SCENE_REQUIRED, where, "scene") and not isinstance(doc, dict):
            return None
        meta = doc.get("meta", {})
        if not isinstance(meta, dict):
            self.err(f"{where}.meta", f"must be a JSON object, got {type(meta).__name__}", "use {} or leave it out")
            meta = {}
        rooms = self._rooms(doc.get("rooms", []), where)
        room_ids = {r.room_id for r in rooms}
        objects, visuals, object_ids = self._objects(doc.get("objects", []), where, sid or "scene", room_ids)
        edges = self._edges(doc.get("edges", []), where, object_ids)
        if sid is None:
            return None
        scene_meta = {"source": SOURCE_NAME, "synthetic": False, **meta}
        return Scene(sid, objects=objects, edges=edges, rooms=rooms, meta=scene_meta), visuals

    def _scene_id(self, doc: Any, where: str, seen_scenes: set[str]) -> tuple[str | None, str]:
        """(the scene's checked id or None, ``where`` with the id appended); records the id in ``seen_scenes``."""
        sid = None
        if isinstance(doc, dict) and "scene_id" in doc:
            sid = self.string(doc["scene_id"], f"{where}.scene_id")
        if sid is not None:
            if not _SCENE_ID_RE.match(sid):
                self.err(
                    f"{where}.scene_id",
                    f"{sid!r} is not a safe file name",
                    "use letters, digits, '_', '-' and '.' only (not starting with '.' or '-')",
                )
            elif sid in seen_scenes:
                self.err(f"{where}.scene_id", f"duplicate scene id {sid!r}", "scene ids must be unique in an import")
            seen_scenes.add(sid)
            where = f"{where} (scene_id {sid!r})"
        return sid, where

    def _rooms(self, raw_rooms: Any, where: str) -> list[Room]:
        """The scene's valid rooms (unique ids), in file order."""
        rooms: list[Room] = []
        room_ids: set[str] = set()
        if not isinstance(raw_rooms, list):
            self.err(f"{where}.rooms", f"must be a list, got {type(raw_rooms).__name__}", "use [] or leave it out")
            raw_rooms = []
        for i, r in enumerate(raw_rooms):
            rw = f"{where}.rooms[{i}]"
            if not self.fields(r, ROOM_FIELDS, ROOM_FIELDS, rw, "room"):
                continue
            rid = self.string(r["room_id"], f"{rw}.room_id")
            rtype = self.string(r["room_type"], f"{rw}.room_type")
            if rid is None or rtype is None:
                continue
            if rid in room_ids:
                self.err(f"{rw}.room_id", f"duplicate room id {rid!r}", "room ids must be unique within a scene")
                continue
            room_ids.add(rid)
            rooms.append(Room(rid, rtype))
        return rooms

    def _objects(
        self, raw_objects: Any, where: str, sid: str, room_ids: set[str]
    ) -> tuple[list[ObjectNode], list[list[float] | None], set[str]]:
        """(the valid objects, their ``visual`` lists, every object id seen, valid or not)."""
        objects: list[ObjectNode] = []
        visuals: list[list[float] | None] = []
        object_ids: set[str] = set()
        if not isinstance(raw_objects, list):
            self.err(
                f"{where}.objects",
                f"must be a list of object dicts, got {type(raw_objects).__name__}",
                'write "objects": [{"object_id": ..., "category": ..., "center": [x, y, z], "size": [x, y, z]}]',
            )
            raw_objects = []
        if len(raw_objects) > self.limits.max_elements:
            self.err(
                f"{where}.objects",
                str(self.limits.refuse("max_elements", "lists too many objects", len(raw_objects))).rstrip("."),
                "split the scene, or raise the limit",
            )
            raw_objects = []
        for j, o in enumerate(raw_objects):
            node, vis = self.object(o, f"{where}.objects[{j}]", sid, room_ids, object_ids)
            if node is not None:
                objects.append(node)
                visuals.append(vis)
        return objects, visuals, object_ids

    def _edges(self, raw_edges: Any, where: str, object_ids: set[str]) -> list[Edge]:
        """The scene's valid edges (objects or ``[subject, relation, object]`` lists between known object ids)."""
        edges: list[Edge] = []
        if not isinstance(raw_edges, list):
            self.err(f"{where}.edges", f"must be a list, got {type(raw_edges).__name__}", "use [] or leave it out")
            raw_edges = []
        for k, e in enumerate(raw_edges):
            ew = f"{where}.edges[{k}]"
            if isinstance(e, dict):
                if not self.fields(e, EDGE_FIELDS, EDGE_FIELDS, ew, "edge"):
                    continue
                triple = [e["subject"], e["relation"], e["object"]]
            elif isinstance(e, list) and len(e) == 3:
                triple = list(e)
            else:
                self.err(ew, f"must be [subject, relation, object], got {e!r}", 'write e.g. ["lamp", "on", "desk"]')
                continue
            subj = self.string(triple[0], f"{ew}[0] (subject)")
            rel = self.string(triple[1], f"{ew}[1] (relation)")
            obj = self.string(triple[2], f"{ew}[2] (object)")
            if subj is None or rel is None or obj is None:
                continue
            bad = [x for x in (subj, obj) if x not in object_ids]
            if bad:
                self.err(
                    ew,
                    f"refers to unknown object id(s) {bad}",
                    "use object_ids of objects in the same scene (check the spelling)",
                )
                continue
            edges.append(Edge(subj, rel, obj))
        return edges

    def object(
        self, o: Any, where: str, sid: str, room_ids: set[str], object_ids: set[str]
    ) -> tuple[ObjectNode | None, list[float] | None]:
        """One object document as an :class:`ObjectNode` and its ``visual`` list (None when not given), or
        (None, None) when it has a problem; ``object_ids`` collects every object id seen."""
        n0 = len(self.problems)
        oid = None
        if isinstance(o, dict) and "object_id" in o:
            oid = self.string(o["object_id"], f"{where}.object_id")
        if oid is not None:
            if oid in object_ids:
                self.err(
                    f"{where}.object_id",
                    f"duplicate object id {oid!r}",
                    "object ids must be unique within a scene; rename one of them",
                )
            object_ids.add(oid)
            where = f"{where} (object_id {oid!r})"
        if not self.fields(o, OBJECT_FIELDS, OBJECT_REQUIRED, where, "object") and not isinstance(o, dict):
            return None, None
        category = self.string(o.get("category"), f"{where}.category") if "category" in o else None
        asset_id = self.string(o["asset_id"], f"{where}.asset_id") if "asset_id" in o else None
        caption = self.string(o["caption"], f"{where}.caption", nonempty=False) if "caption" in o else ""
        short = (
            self.string(o["short_caption"], f"{where}.short_caption", nonempty=False) if "short_caption" in o else ""
        )
        center = self.vec3(o["center"], f"{where}.center", size=False) if "center" in o else None
        size = self.vec3(o["size"], f"{where}.size", size=True) if "size" in o else None
        room = o.get("room")
        if room is not None and self.string(room, f"{where}.room") is not None and str(room) not in room_ids:
            self.err(
                f"{where}.room",
                f"refers to room {room!r}, which the scene does not declare (declared: {sorted(room_ids) or 'none'})",
                "add the room to the scene's 'rooms' or set null",
            )
        materials = self._materials(o.get("materials"), f"{where}.materials")
        explicit = self.labels(o["labels"], f"{where}.labels") if "labels" in o else None
        extra = o.get("extra", {})
        if not isinstance(extra, dict):
            self.err(f"{where}.extra", f"must be a JSON object, got {type(extra).__name__}", "use {} or leave it out")
        visual = self._visual(o.get("visual"), f"{where}.visual")
        if len(self.problems) > n0 or oid is None or category is None or center is None or size is None:
            return None, None
        try:
            labels = derive_labels(category, size, materials, explicit, asset_id=asset_id or oid)
        except ValueError as exc:  # pragma: no cover - inputs are checked above
            self.err(where, str(exc).rstrip("."), "fix the object's size/materials")
            return None, None
        self.explicit_labels += explicit is not None
        node_extra = dict(extra) if isinstance(extra, dict) else {}
        if materials:
            node_extra.setdefault("materials", list(materials))
        node = ObjectNode(
            object_id=oid,
            asset_id=asset_id or f"{sid}:{oid}",
            category=category,
            labels=labels,
            center=center,
            size=size,
            room=room,
            caption=caption or "",
            short_caption=short or "",
            extra=node_extra,
        )
        return node, [float(x) for x in visual] if visual is not None else None

    def _materials(self, materials: Any, where: str) -> list[str] | None:
        """An object's ``materials`` when given as a list of non-empty names, else None (a problem unless absent)."""
        if materials is not None and not (
            isinstance(materials, list) and all(isinstance(m, str) and m.strip() for m in materials)
        ):
            self.err(
                where,
                f"must be a list of non-empty material names, got {materials!r}",
                'write e.g. ["oak wood", "brushed steel"]; leave it out when unknown',
            )
            return None
        return materials

    def _visual(self, visual: Any, where: str) -> list[int | float] | None:
        """An object's ``visual`` embedding when given as a non-empty list of finite numbers, else None (a problem
        unless absent)."""
        if visual is not None and not (
            isinstance(visual, list) and visual and all(_is_number(x) and _is_finite(x) for x in visual)
        ):
            self.err(
                where,
                "must be a non-empty list of finite numbers (the object's image embedding)",
                "write it as [0.12, -0.03, ...] or leave it out for every object",
            )
            return None
        return visual


def _read_scene_text(path: Path, limits: InputLimits | None) -> str:
    try:
        return read_text_file(path, "scene-graph file", limits)
    except InputFileError as exc:
        raise SceneGraphFormatError(str(path), [f"{exc.problem}. Fix: {exc.fix}"]) from None


def _scene_docs(path: Path, limits: InputLimits | None = None) -> list[tuple[Any, str]]:
    """(scene document, its place for messages) from a file, a .jsonl file or a folder of .json files."""
    if path.is_dir():
        files = sorted(path.glob("*.json"))
        if not files:
            raise FileNotFoundError(f"No *.json files in folder {path}; put one scene per file there.")
        out: list[tuple[Any, str]] = []
        for f in files:
            doc = _parse_json(_read_scene_text(f, limits), str(f), limits)
            if isinstance(doc, dict) and "scenes" in doc:
                out += _top_level(doc, str(f), str(path))
            else:
                out.append((doc, str(f)))
        return out
    if not path.is_file():
        raise FileNotFoundError(
            f"Scene-graph file {path} does not exist; pass --file SCENES.json (or .jsonl, or a folder)."
        )
    text = _read_scene_text(path, limits)
    if path.suffix.lower() == ".jsonl":
        docs = []
        for n, line in enumerate(text.splitlines(), start=1):
            if line.strip():
                docs.append((_parse_json(line, f"{path} line {n}", limits), f"line {n}"))
        if not docs:
            raise SceneGraphFormatError(str(path), ["the file has no scenes. Fix: write one scene object per line"])
        return docs
    return _top_level(_parse_json(text, str(path), limits), "", str(path))


def _top_level(doc: Any, prefix: str, source: str) -> list[tuple[Any, str]]:
    c = _Checker()
    where = prefix or "top level"
    if c.fields(doc, TOP_FIELDS, TOP_FIELDS, where, "scene-graph document") and not isinstance(doc["scenes"], list):
        c.err(
            f"{where}.scenes",
            f"must be a list of scene objects, got {type(doc['scenes']).__name__}",
            'write {"scenes": [{"scene_id": ..., "objects": [...]}]}',
        )
    if c.problems:
        raise SceneGraphFormatError(source, c.problems)
    sep = ": " if prefix else ""
    return [(s, f"{prefix}{sep}scenes[{i}]") for i, s in enumerate(doc["scenes"])]


def read_scene_graphs(path: str | Path, limits: InputLimits | None = None) -> tuple[list[Scene], int]:
    """Parse and validate a plain-JSON scene-graph file (or ``.jsonl`` file, or folder) into scenes.

    Returns:
        (scenes with labels derived and a ``"visual"`` array ``[n_objects, d_vis]`` where given, number of objects
        with explicit labels). No ``"text"`` array yet (:func:`write_memory` adds it).

    Args:
        path: the file, ``.jsonl`` file or folder.
        limits: file size, JSON depth and objects-per-scene limits (default :meth:`InputLimits.from_env`).

    Raises:
        SceneGraphFormatError: every problem found (place, what, fix); also a file that is not UTF-8, too large
            or nested too deep, and an import without any object.
        FileNotFoundError: the path does not exist.
    """
    path = Path(path)
    limits = limits or InputLimits.from_env()
    docs = _scene_docs(path, limits)
    c = _Checker(limits)
    parsed: list[tuple[Scene, list[list[float] | None], str]] = []
    seen: set[str] = set()
    for doc, where in docs:
        res = c.scene(doc, where, seen)
        if res is not None:
            parsed.append((res[0], res[1], where))
    if not docs:
        c.err("scenes", "is empty", "give at least one scene")
    elif parsed and not c.problems and not any(s.n_objects for s, _, _ in parsed):
        c.err(
            "scenes",
            f"hold no objects ({len(parsed)} scene(s), 0 objects), so there is nothing to import",
            "give every scene its 'objects' (a scene memory without objects cannot be queried)",
        )
    # visual: all or nothing, one length
    with_vis = [(s, w, v) for s, vs, w in parsed for v in vs if v is not None]
    if with_vis:
        dims = Counter(len(v) for _, _, v in with_vis)
        dim = dims.most_common(1)[0][0]
        for scene, where, visuals in ((s, w, vs) for s, vs, w in parsed):
            for o, v in zip(scene.objects, visuals, strict=True):
                ow = f"{where} (scene_id {scene.scene_id!r}): object_id {o.object_id!r}.visual"
                if v is None:
                    c.err(
                        ow,
                        "is missing while other objects give one",
                        "give every object of every scene a 'visual' embedding, or none of them",
                    )
                elif len(v) != dim:
                    c.err(
                        ow,
                        f"has {len(v)} numbers, the other objects {dim}",
                        "all visual embeddings must have the same length (one image encoder)",
                    )
    if c.problems:
        raise SceneGraphFormatError(str(path), c.problems)
    scenes = []
    for scene, visuals, _ in parsed:
        if with_vis:
            d = len(with_vis[0][2])
            scene.arrays["visual"] = np.asarray(visuals, dtype=np.float32).reshape(len(visuals), d)
        scenes.append(scene)
    return scenes, c.explicit_labels


def import_scene_graphs(
    path: str | Path,
    out: str | Path,
    text_encoder: str | None = None,
    force: bool = False,
    append: bool = False,
    progress: bool = False,
    limits: InputLimits | None = None,
) -> ImportReport:
    """Import a plain-JSON scene-graph file (or ``.jsonl`` / folder) into a memory root; returns the report.

    Args:
        path: ``SCENES.json`` (``{"scenes": [...]}``), ``SCENES.jsonl`` (one scene per line) or a folder of
            ``*.json`` files.
        out: memory root to write; must be empty/absent unless ``force`` (replace a memory root) or ``append``.
        text_encoder: spec for the captions' ``"text"`` array (None = bundled MiniLM; ``"hashing:64"`` for tests).
        force: replace an existing memory root (with ``append``: replace scenes with the same ids).
        append: add the scenes to the memory root at ``out``.
        progress: progress bars (on a terminal).
        limits: input size limits (default :meth:`InputLimits.from_env`; see :mod:`frame_retrieval.limits`).
    """
    scenes, n_explicit = read_scene_graphs(path, limits)
    report = ImportReport(source=SOURCE_NAME, explicit_labels=n_explicit)
    return write_import(
        scenes,
        out,
        report,
        SOURCE_NAME,
        text_encoder=text_encoder,
        force=force,
        append=append,
        progress=progress,
        file=Path(path).name,
    )


__all__ = [
    "SOURCE_NAME",
    "ImportReport",
    "SceneGraphFormatError",
    "derive_labels",
    "import_scene_graphs",
    "read_scene_graphs",
    "write_import",
    "write_memory",
]

"""The protocol as data: :class:`Protocol`, :class:`Pair`, and its four files.

A protocol directory holds:

* ``protocol.json``: version, kind, seed, memory root + content hash, split scene ids, training pool object ids
  per train scene, per-scene summaries (objects, rooms), counts, the rules used.
* ``compositions.json``: ``{format, version, compositions: [...]}``, the 60 compositions (name, class, attributes,
  unseen, head noun).
* ``pairs.jsonl``: one line per kept composition-scene combination (split, scene_id, composition, class, targets,
  near_misses, unknown, query_ids). Each query id on a val/test line is one query-scene pair.
* ``queries.json``: ``{format, version, queries: {composition: [{query_id, text, kind}, ...]}}``.

See docs/protocol.md for every field. Files are written atomically and byte-deterministically.
"""

from __future__ import annotations

import io
import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from frame_retrieval._io import atomic_write_text
from frame_retrieval._wording import fix
from frame_retrieval.protocol.paraphrase import QueryForm

logger = logging.getLogger(__name__)

PROTOCOL_VERSION: Final[int] = 1
#: ``format`` of each top-level JSON document (the project convention: every document carries format + version).
FORMATS: Final[dict[str, str]] = {
    "protocol.json": "frame-protocol",
    "compositions.json": "frame-protocol-compositions",
    "queries.json": "frame-protocol-queries",
}
PROTOCOL_KIND: Final[str] = "fixed_split"  # k-fold protocols are a kfold.json folder of fixed-split folds (protocol.kfold)
SPLITS: Final[tuple[str, ...]] = ("train", "val", "test")
PROTOCOL_FILES: Final[tuple[str, ...]] = ("protocol.json", "compositions.json", "pairs.jsonl", "queries.json")


class ProtocolError(ValueError):
    """A protocol directory is missing, incomplete, corrupt, or a protocol cannot be built from the given scenes."""


@dataclass(frozen=True)
class Pair:
    """One kept composition-scene combination.

    On val/test lines each query id is one query-scene pair (the paper's count); train lines are the training
    units of learned baselines, with targets / near-misses / unknown restricted to the asset-disjoint pool.

    Attributes:
        split: ``"train"``, ``"val"`` or ``"test"``.
        scene_id: the scene.
        composition: the composition name.
        cls: its class, ``"C1"`` .. ``"C6"``.
        targets: object ids with every required attribute a known positive (>= 1).
        near_misses: object ids with all but one required attribute positive and the remaining one a known negative
            (empty for C1).
        unknown: object ids whose target status is undetermined: no required attribute negative, at least one unknown.
            (Real data only; the embedded world labels everything.) Evaluation may exclude them.
        query_ids: the query forms asked on this scene.
    """

    split: str
    scene_id: str
    composition: str
    cls: str
    targets: tuple[str, ...]
    near_misses: tuple[str, ...]
    unknown: tuple[str, ...]
    query_ids: tuple[str, ...]

    @property
    def n_pairs(self) -> int:
        """Number of query-scene pairs this combination yields."""
        return len(self.query_ids)

    def to_json(self) -> dict[str, Any]:
        return {
            "split": self.split,
            "scene_id": self.scene_id,
            "composition": self.composition,
            "class": self.cls,
            "targets": list(self.targets),
            "near_misses": list(self.near_misses),
            "unknown": list(self.unknown),
            "query_ids": list(self.query_ids),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Pair:
        return cls(
            split=str(d["split"]),
            scene_id=str(d["scene_id"]),
            composition=str(d["composition"]),
            cls=str(d["class"]),
            targets=tuple(str(x) for x in d["targets"]),
            near_misses=tuple(str(x) for x in d["near_misses"]),
            unknown=tuple(str(x) for x in d.get("unknown", [])),
            query_ids=tuple(str(x) for x in d["query_ids"]),
        )


@dataclass
class Protocol:
    """A built (or loaded) retrieval protocol.

    Attributes:
        meta: the content of ``protocol.json``.
        compositions: the content of ``compositions.json`` (list of dicts, composition order).
        all_pairs: every kept combination, train, val then test.
        queries: composition -> its frozen query forms.
        root: the directory it was loaded from / saved to (None when only in memory).
    """

    meta: dict[str, Any]
    compositions: list[dict[str, Any]]
    all_pairs: list[Pair]
    queries: dict[str, list[QueryForm]]
    root: Path | None = None
    _query_index: dict[str, QueryForm] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._query_index = {q.query_id: q for forms in self.queries.values() for q in forms}

    # ---- accessors ------------------------------------------------------------------------------------------
    @property
    def version(self) -> int:
        return int(self.meta["version"])

    @property
    def seed(self) -> int:
        return int(self.meta["seed"])

    @property
    def splits(self) -> dict[str, list[str]]:
        """split name -> scene ids (sorted)."""
        return {k: list(v) for k, v in self.meta["splits"].items()}

    @property
    def train_pool(self) -> dict[str, list[str]]:
        """train scene id -> object ids in the asset-disjoint training pool (scene order)."""
        return {k: list(v) for k, v in self.meta["train_pool"].items()}

    @property
    def memory_root(self) -> Path | str | None:
        """The scene memory the protocol was built from (None when built from in-memory scenes): a path, or a
        ``postgresql://`` URL as text (see :func:`frame_retrieval.memory.db.memory_location`)."""
        from frame_retrieval.memory.db import memory_location

        root = self.meta["memory"].get("root")
        return memory_location(root) if root else None

    @property
    def memory_hash(self) -> str | None:
        h = self.meta["memory"].get("content_hash")
        return str(h) if h else None

    @property
    def synthetic(self) -> bool:
        """True when the scene memories come from the embedded synthetic world."""
        return bool(self.meta["memory"].get("synthetic", False))

    @property
    def seen_compositions(self) -> list[str]:
        return [c["name"] for c in self.compositions if not c["unseen"]]

    @property
    def unseen_compositions(self) -> list[str]:
        return [c["name"] for c in self.compositions if c["unseen"]]

    def composition_class(self, name: str) -> str:
        for c in self.compositions:
            if c["name"] == name:
                return str(c["class"])
        raise KeyError(f"Unknown composition {name!r}; the protocol has {len(self.compositions)} compositions.")

    def pairs(self, split: str) -> list[Pair]:
        """The kept composition-scene combinations of ``split`` (``"train"``, ``"val"`` or ``"test"``)."""
        if split not in SPLITS:
            raise ValueError(f"Unknown split {split!r}; allowed: {', '.join(SPLITS)}.")
        return [p for p in self.all_pairs if p.split == split]

    def n_pairs(self, split: str) -> int:
        """Number of query-scene pairs of ``split`` (combinations x query forms)."""
        return sum(p.n_pairs for p in self.pairs(split))

    def queries_for(self, composition: str) -> list[QueryForm]:
        """The 10 frozen query forms of ``composition``."""
        try:
            return list(self.queries[composition])
        except KeyError:
            raise KeyError(
                f"Unknown composition {composition!r}; the protocol has queries for {len(self.queries)} compositions."
            ) from None

    def query(self, query_id: str) -> QueryForm:
        """One query form by id (``"<composition>/qNN"``)."""
        try:
            return self._query_index[query_id]
        except KeyError:
            raise KeyError(f"Unknown query id {query_id!r}; ids look like 'fabric_chair/q03'.") from None

    def query_scene_pairs(self, split: str) -> Iterator[tuple[QueryForm, Pair]]:
        """Every query-scene pair of ``split`` as (query form, its combination), in file order."""
        for p in self.pairs(split):
            for qid in p.query_ids:
                yield self._query_index[qid], p

    # ---- files ----------------------------------------------------------------------------------------------
    def save(self, out: str | Path) -> Path:
        """Write the four protocol files into ``out`` (created if needed), atomically; returns ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        _write_atomic(out / "protocol.json", _dumps(self.meta))
        comps = {"format": FORMATS["compositions.json"], "version": PROTOCOL_VERSION, "compositions": self.compositions}
        _write_atomic(out / "compositions.json", _dumps(comps))
        lines = "".join(json.dumps(p.to_json(), separators=(",", ":")) + "\n" for p in self.all_pairs)
        _write_atomic(out / "pairs.jsonl", lines)
        q = {name: [f.to_json() for f in forms] for name, forms in self.queries.items()}
        qdoc = {"format": FORMATS["queries.json"], "version": PROTOCOL_VERSION, "queries": q}
        _write_atomic(out / "queries.json", _dumps(qdoc))
        self.root = out
        logger.info("wrote protocol to %s", out)
        return out

    @classmethod
    def load(cls, directory: str | Path) -> Protocol:
        """Load a protocol directory; raises :class:`ProtocolError` naming the file and what is wrong."""
        d = Path(directory)
        hint = "Build one with: frame protocol build --world WORLD_DIR --out DIR"
        if d.exists() and not d.is_dir():
            raise ProtocolError(
                f"{str(d)!r} is a file, not a protocol directory (a folder holding {', '.join(PROTOCOL_FILES)}). "
                f"Point at the folder given to `frame protocol build --out`. {hint}"
            )
        if not d.is_dir():
            raise ProtocolError(f"Protocol directory {str(d)!r} does not exist. {hint}")
        missing = [f for f in PROTOCOL_FILES if not (d / f).is_file()]
        if missing and (d / "kfold.json").is_file():
            raise ProtocolError(
                f"{str(d)!r} is a k-fold protocol (kfold.json): "
                + fix(
                    f"load it with KFoldProtocol.load, or one fold with Protocol.load('{d}/fold0'). "
                    f"`frame bench --protocol {d}` runs every fold.",
                    f"`frame bench --protocol {d}` runs every fold; for one fold pass --protocol {d}/fold0.",
                )
            )
        if missing:
            raise ProtocolError(f"Protocol directory {str(d)!r} lacks {', '.join(missing)}. {hint}")
        meta = _read_document(
            d / "protocol.json", ("version", "kind", "seed", "memory", "splits", "train_pool", "counts")
        )
        if meta["kind"] != PROTOCOL_KIND:
            raise ProtocolError(
                f"{d / 'protocol.json'}: protocol kind {meta['kind']!r} is not supported (allowed: {PROTOCOL_KIND!r})."
            )
        if not isinstance(meta["splits"], dict) or set(meta["splits"]) != set(SPLITS):
            raise ProtocolError(f"{d / 'protocol.json'}: 'splits' must have exactly the keys {', '.join(SPLITS)}.")
        comps = _read_document(d / "compositions.json", ("compositions",))["compositions"]
        if not isinstance(comps, list) or not all(isinstance(c, dict) and "name" in c for c in comps):
            raise ProtocolError(f"{d / 'compositions.json'}: expected a list of composition objects with a 'name'.")
        names = {c["name"] for c in comps}
        qraw = _read_document(d / "queries.json", ("queries",))["queries"]
        if not isinstance(qraw, dict):
            raise ProtocolError(f"{d / 'queries.json'}: 'queries' must map composition -> list of query forms.")
        queries: dict[str, list[QueryForm]] = {}
        for name, forms in qraw.items():
            if name not in names:
                raise ProtocolError(f"{d / 'queries.json'}: composition {name!r} is not in compositions.json.")
            try:
                queries[name] = [
                    QueryForm(query_id=str(f["query_id"]), composition=name, text=str(f["text"]), kind=f["kind"])
                    for f in forms
                ]
            except (KeyError, TypeError) as e:
                raise ProtocolError(
                    f"{d / 'queries.json'}: query forms of {name!r} must be objects with query_id, text, kind ({e})."
                ) from None
        pairs = _read_pairs(d / "pairs.jsonl", meta, names, {q.query_id for forms in queries.values() for q in forms})
        return cls(meta=meta, compositions=comps, all_pairs=pairs, queries=queries, root=d)


def _read_pairs(path: Path, meta: dict[str, Any], names: set[str], qids: set[str]) -> list[Pair]:
    """The pairs of ``pairs.jsonl``, each checked against the splits, compositions and query ids of the protocol."""
    scene_split = {s: sp for sp, ids in meta["splits"].items() for s in ids}
    pairs: list[Pair] = []
    with io.StringIO(_read_text(path)) as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            where = f"{path}:{lineno}"
            try:
                p = Pair.from_json(json.loads(line))
            except json.JSONDecodeError as e:
                raise ProtocolError(
                    f"{where}: not valid JSON ({e.msg}). The file is corrupt; rebuild it."
                ) from None
            except RecursionError:
                raise ProtocolError(f"{where}: nested too deep to be a pair. The file is corrupt; rebuild it.") from None
            except (KeyError, TypeError, AttributeError) as e:
                raise ProtocolError(f"{where}: missing or malformed field ({e}). Rebuild the protocol.") from None
            if p.split not in SPLITS:
                raise ProtocolError(f"{where}: unknown split {p.split!r} (allowed: {', '.join(SPLITS)}).")
            if scene_split.get(p.scene_id) != p.split:
                raise ProtocolError(f"{where}: scene {p.scene_id!r} is not a {p.split} scene in protocol.json.")
            if p.composition not in names:
                raise ProtocolError(f"{where}: composition {p.composition!r} is not in compositions.json.")
            bad = [q for q in p.query_ids if q not in qids]
            if bad:
                raise ProtocolError(f"{where}: query ids {bad} are not in queries.json.")
            if not p.targets:
                raise ProtocolError(f"{where}: a kept combination must have at least one target.")
            pairs.append(p)
    return pairs


def _dumps(obj: Any) -> str:
    return json.dumps(obj, indent=2, ensure_ascii=False) + "\n"


def _read_document(path: Path, fields: tuple[str, ...]) -> dict[str, Any]:
    """Read a top-level JSON document and check its ``format``, ``version`` and required ``fields``."""
    doc = _read_json(path)
    hint = "Rebuild it with: frame protocol build --world WORLD_DIR --out DIR"
    if not isinstance(doc, dict):
        raise ProtocolError(f"{path}: expected a JSON object, got {type(doc).__name__}. {hint}")
    want = FORMATS[path.name]
    if doc.get("format") != want:
        raise ProtocolError(f"{path}: 'format' is {doc.get('format')!r}, expected {want!r}. {hint}")
    if doc.get("version") != PROTOCOL_VERSION:
        raise ProtocolError(
            f"{path}: protocol version {doc.get('version')!r}, this code reads version {PROTOCOL_VERSION}. {hint}"
        )
    missing = [f for f in fields if f not in doc]
    if missing:
        raise ProtocolError(f"{path}: missing field(s) {', '.join(missing)}. {hint}")
    return doc


def _read_text(path: Path) -> str:
    """The UTF-8 text of a protocol file, or a :class:`ProtocolError` saying why it cannot be read."""
    from frame_retrieval.limits import describe_unicode_error

    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProtocolError(f"{path}: not UTF-8 text ({describe_unicode_error(e)}). The file is corrupt; rebuild it.") from None
    except IsADirectoryError:
        raise ProtocolError(f"{path}: is a folder, not a file. Remove it and rebuild the protocol.") from None


def _read_json(path: Path) -> Any:
    from frame_retrieval.limits import InputLimitError, check_json_depth

    text = _read_text(path)
    try:
        check_json_depth(text, str(path), cli=False)
        return json.loads(text)
    except InputLimitError as e:
        raise ProtocolError(f"{e} The file is corrupt; rebuild it.") from None
    except json.JSONDecodeError as e:
        raise ProtocolError(
            f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg}). The file is corrupt; rebuild it."
        ) from None


def _write_atomic(path: Path, text: str) -> None:
    atomic_write_text(path, text)


__all__ = [
    "FORMATS",
    "PROTOCOL_FILES",
    "PROTOCOL_KIND",
    "PROTOCOL_VERSION",
    "SPLITS",
    "Pair",
    "Protocol",
    "ProtocolError",
]

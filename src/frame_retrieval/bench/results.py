"""Result files: one JSON file per method and split (and fold), written atomically.

Layout (``results_dir`` is e.g. ``results/``)::

    results/<method>/<split>.json          # one run on one split (split: "val" or "test")
    results/<method>/<split>.fold<k>.json  # fold k of a k-fold protocol (issue 5); k = 0, 1, ...

A file holds ``{"meta": {...}, "rows": [...]}``:

* ``meta``: ``format`` (:data:`FORMAT`), ``method``, ``split``, ``fold`` (int or null), ``group`` and
  ``paper_name`` (from the registry, so reports need no registry), ``hashes`` (``world``, ``protocol``,
  ``probes``, ``config``, ...; null where not applicable), ``config`` (the method's parameters and run settings),
  ``synthetic`` (true for the embedded world), ``created`` (UTC ISO time), ``machine``, ``n_pairs``,
  optional ``skipped`` (a reason when the method could not run on this memory, with no rows).
* ``rows``: one per query-scene pair: ``scene_id``, ``composition``, ``class`` (C1-C6), ``query_id``, ``query``,
  ``target_ranks`` (1-based ranks of *every* target in the method's full ranking, ascending), ``n_targets``,
  ``n_objects``, ``top_ids`` (the first :data:`DEFAULT_TOP` ranked ids, for inspection), ``decompose_ms``,
  ``score_ms``.

Why ranks rather than full rankings: P@1, Hit@5, RR and AP are functions of the targets' ranks alone
(AP = (1/|G|) sum_j j / rank_j), so ``target_ranks`` reproduces the paper's metrics exactly while keeping files
small (the full val ranking of one method would be ~9 MB). ``top_ids`` keeps enough of the ranking to read
what a method answered.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import re
import sys
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

from frame_retrieval._io import atomic_write_text

logger = logging.getLogger(__name__)

#: Format tag of result files; bump on incompatible changes.
FORMAT = "frame-results/1"
#: How many top-ranked ids a row keeps for inspection.
DEFAULT_TOP = 10

_FILE_RE = re.compile(r"^(?P<split>[A-Za-z0-9_\-]+?)(?:\.fold(?P<fold>\d+))?\.json$")
_META_REQUIRED = ("format", "method", "split", "hashes", "synthetic")
_ROW_REQUIRED = (
    "scene_id",
    "composition",
    "class",
    "query_id",
    "target_ranks",
    "n_objects",
    "decompose_ms",
    "score_ms",
)


@dataclass
class PairRow:
    """The outcome of one query-scene pair.

    Attributes:
        scene_id: the scene.
        composition: the composition name (``"fabric_chair"``).
        cls: its class, ``"C1"`` .. ``"C6"`` (stored as ``"class"``).
        query_id: the query form's id (e.g. ``"fabric_chair/3"``).
        target_ranks: 1-based ranks of every target in the full ranking, ascending.
        n_objects: objects in the scene (the length of the ranking).
        decompose_ms: query-side time (decomposition / query encoding), ms.
        score_ms: scene-side time (scoring and sorting), ms.
        query: the query text.
        n_targets: ``|G|``; equals ``len(target_ranks)`` for a full ranking.
        top_ids: the first ranked object ids.
    """

    scene_id: str
    composition: str
    cls: str
    query_id: str
    target_ranks: list[int]
    n_objects: int
    decompose_ms: float
    score_ms: float
    query: str = ""
    n_targets: int = -1
    top_ids: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.n_targets < 0:
            self.n_targets = len(self.target_ranks)

    @property
    def latency_ms(self) -> float:
        """Decomposition plus scoring time, ms."""
        return self.decompose_ms + self.score_ms

    def to_json(self) -> dict[str, Any]:
        return {
            "scene_id": self.scene_id,
            "composition": self.composition,
            "class": self.cls,
            "query_id": self.query_id,
            "query": self.query,
            "target_ranks": list(self.target_ranks),
            "n_targets": self.n_targets,
            "n_objects": self.n_objects,
            "top_ids": list(self.top_ids),
            "decompose_ms": self.decompose_ms,
            "score_ms": self.score_ms,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any], where: str = "row") -> PairRow:
        missing_keys = [k for k in _ROW_REQUIRED if k not in d]
        if missing_keys:
            raise ValueError(f"{where}: missing field(s) {missing_keys}; a row needs {list(_ROW_REQUIRED)}.")
        ranks = [int(r) for r in d["target_ranks"]]
        n_obj = int(d["n_objects"])
        n_t = int(d.get("n_targets", len(ranks)))
        if ranks != sorted(set(ranks)) or (ranks and (ranks[0] < 1 or ranks[-1] > n_obj)):
            raise ValueError(
                f"{where}: target_ranks must be distinct, ascending, within 1..n_objects={n_obj}; got {ranks}."
            )
        if n_t < max(1, len(ranks)):
            raise ValueError(f"{where}: n_targets={n_t} must be >= 1 and >= len(target_ranks)={len(ranks)}.")
        return cls(
            scene_id=str(d["scene_id"]),
            composition=str(d["composition"]),
            cls=str(d["class"]),
            query_id=str(d["query_id"]),
            target_ranks=ranks,
            n_objects=n_obj,
            decompose_ms=float(d["decompose_ms"]),
            score_ms=float(d["score_ms"]),
            query=str(d.get("query", "")),
            n_targets=n_t,
            top_ids=[str(x) for x in d.get("top_ids", [])],
        )


def make_row(
    scene_id: str,
    composition: str,
    cls: str,
    query_id: str,
    ranked_ids: Sequence[str],
    targets: Collection[str],
    decompose_ms: float,
    score_ms: float,
    query: str = "",
    top: int = DEFAULT_TOP,
) -> PairRow:
    """Build a :class:`PairRow` from a method's full ranking.

    Args:
        ranked_ids: every object id of the scene, best first (``RankResult.object_ids``).
        targets: the pair's target ids (non-empty; every one must appear in ``ranked_ids``).
        top: how many leading ids to keep in ``top_ids``.
    """
    if not targets:
        raise ValueError(f"Pair ({scene_id}, {query_id}) has no targets; the protocol keeps only pairs with a target.")
    pos = {oid: i + 1 for i, oid in enumerate(ranked_ids)}
    if len(pos) != len(ranked_ids):
        raise ValueError(f"Pair ({scene_id}, {query_id}): the ranking lists an object more than once.")
    absent = sorted(t for t in targets if t not in pos)
    if absent:
        raise ValueError(
            f"Pair ({scene_id}, {query_id}): target(s) {absent} are not in the ranking; methods must rank every "
            "object of the scene (a full ranking)."
        )
    return PairRow(
        scene_id=scene_id,
        composition=composition,
        cls=cls,
        query_id=query_id,
        target_ranks=sorted(pos[t] for t in set(targets)),
        n_objects=len(ranked_ids),
        decompose_ms=float(decompose_ms),
        score_ms=float(score_ms),
        query=query,
        n_targets=len(set(targets)),
        top_ids=list(ranked_ids[:top]),
    )


@dataclass
class ResultMeta:
    """Metadata of one result file (see the module docstring for each field)."""

    method: str
    split: str
    hashes: dict[str, str | None] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    synthetic: bool = False
    fold: int | None = None
    group: str | None = None
    paper_name: str | None = None
    created: str = ""
    machine: dict[str, Any] = field(default_factory=dict)
    skipped: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.created:
            self.created = datetime.now(UTC).isoformat(timespec="seconds")
        if not self.machine:
            self.machine = machine_info()

    def to_json(self, n_pairs: int) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "method": self.method,
            "split": self.split,
            "fold": self.fold,
            "group": self.group,
            "paper_name": self.paper_name,
            "hashes": dict(self.hashes),
            "config": self.config,
            "synthetic": self.synthetic,
            "created": self.created,
            "machine": self.machine,
            "n_pairs": n_pairs,
            "skipped": self.skipped,
            "extra": self.extra,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any], where: str = "meta") -> ResultMeta:
        missing_keys = [k for k in _META_REQUIRED if k not in d]
        if missing_keys:
            raise ValueError(
                f"{where}: missing metadata field(s) {missing_keys}; result metadata needs {list(_META_REQUIRED)}."
            )
        if d["format"] != FORMAT:
            raise ValueError(f"{where}: format {d['format']!r} is not {FORMAT!r}; rerun the benchmark to rewrite it.")
        fold = d.get("fold")
        return cls(
            method=str(d["method"]),
            split=str(d["split"]),
            hashes={str(k): (None if v is None else str(v)) for k, v in dict(d["hashes"]).items()},
            config=dict(d.get("config") or {}),
            synthetic=bool(d["synthetic"]),
            fold=None if fold is None else int(fold),
            group=d.get("group"),
            paper_name=d.get("paper_name"),
            created=str(d.get("created") or ""),
            machine=dict(d.get("machine") or {"unknown": True}),
            skipped=d.get("skipped"),
            extra=dict(d.get("extra") or {}),
        )


@dataclass
class ResultFile:
    """One method's outcome on one split (and fold): metadata plus one row per query-scene pair."""

    meta: ResultMeta
    rows: list[PairRow]
    path: Path | None = None

    def to_json(self) -> dict[str, Any]:
        return {"meta": self.meta.to_json(len(self.rows)), "rows": [r.to_json() for r in self.rows]}


def machine_info() -> dict[str, Any]:
    """A short description of the machine a run used (no host name)."""
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
    }


def config_hash(config: Any) -> str:
    """A short, stable hash of a JSON-serialisable config (put it in ``hashes["config"]`` to invalidate on change)."""
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def result_path(results_dir: str | Path, method: str, split: str, fold: int | None = None) -> Path:
    """``<results_dir>/<method>/<split>.json``, or ``<split>.fold<k>.json`` for fold ``k``."""
    name = f"{split}.json" if fold is None else f"{split}.fold{int(fold)}.json"
    return Path(results_dir) / method / name


def save_result(result: ResultFile, results_dir: str | Path) -> Path:
    """Write ``result`` to :func:`result_path` atomically (metadata indented, one row per line); returns the path."""
    m = result.meta
    path = result_path(results_dir, m.method, m.split, m.fold)
    doc = result.to_json()
    meta_text = json.dumps(doc["meta"], indent=2, sort_keys=False)
    rows_text = ",\n".join(json.dumps(r, separators=(",", ":")) for r in doc["rows"])
    text = '{\n"meta": ' + meta_text + ',\n"rows": [\n' + rows_text + ("\n" if rows_text else "") + "]\n}\n"
    atomic_write_text(path, text)
    result.path = path
    logger.info("wrote %s (%d pairs)", path, len(result.rows))
    return path


def load_result(path: str | Path) -> ResultFile:
    """Read and validate one result file; a ValueError names the file and the problem."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"No result file {p}; run `frame bench` to create it.") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc}); delete it and rerun `frame bench` for this method.") from exc
    if not isinstance(doc, dict) or set(doc) - {"meta", "rows"} or "meta" not in doc or "rows" not in doc:
        raise ValueError(f"{p}: a result file is an object with exactly the keys 'meta' and 'rows'.")
    meta = ResultMeta.from_json(doc["meta"], where=f"{p} meta")
    rows = [PairRow.from_json(r, where=f"{p} row {i}") for i, r in enumerate(doc["rows"])]
    return ResultFile(meta=meta, rows=rows, path=p)


def load_results(results_dir: str | Path) -> list[ResultFile]:
    """Every result file under ``results_dir`` (``<method>/<split>[.fold<k>].json``), sorted by method, split, fold."""
    root = Path(results_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"Results folder {root} does not exist; run `frame bench --out {root}` first.")
    out: list[ResultFile] = []
    for p in sorted(root.glob("*/*.json")):
        m = _FILE_RE.match(p.name)
        if m is None:
            logger.debug("ignoring %s (not a result file name)", p)
            continue
        res = load_result(p)
        fold = None if m.group("fold") is None else int(m.group("fold"))
        if (res.meta.method, res.meta.split, res.meta.fold) != (p.parent.name, m.group("split"), fold):
            raise ValueError(
                f"{p}: its metadata says method={res.meta.method!r} split={res.meta.split!r} fold={res.meta.fold!r}, "
                f"which does not match its path; files must sit at results/<method>/<split>[.fold<k>].json."
            )
        out.append(res)
    out.sort(key=lambda r: (r.meta.method, r.meta.split, -1 if r.meta.fold is None else r.meta.fold))
    return out


class Missing(NamedTuple):
    """A (method, split, fold) whose result must be (re)computed, and why."""

    method: str
    split: str
    fold: int | None
    reason: str


HashSource = Mapping[str, str | None] | Callable[[str], Mapping[str, str | None]]


def missing(
    methods: Iterable[str],
    splits: Iterable[str],
    results_dir: str | Path,
    hashes: HashSource,
    folds: Iterable[int | None] = (None,),
) -> list[Missing]:
    """The results the only-missing rerun mode must compute.

    A result counts as missing when its file is absent or unreadable, or when any current hash that is not None
    differs from the stored one (a stale result is recomputed, never reused).

    Args:
        methods: method names.
        splits: split names (``"val"``, ``"test"``).
        results_dir: the results folder.
        hashes: the current ``{"world": .., "protocol": .., "probes": .., "config": ..}``; or a function
            ``method -> hashes`` when they differ per method (only probe methods have a probe hash).
        folds: fold numbers, ``(None,)`` for a single split.

    Returns:
        :class:`Missing` entries, in the order of the arguments.
    """
    splits = list(splits)
    folds = list(folds)
    out: list[Missing] = []
    for method in methods:
        current = hashes(method) if callable(hashes) else hashes
        for split in splits:
            for fold in folds:
                path = result_path(results_dir, method, split, fold)
                if not path.exists():
                    out.append(Missing(method, split, fold, "no result file"))
                    continue
                try:
                    stored = load_result(path).meta.hashes
                except (ValueError, OSError) as exc:
                    out.append(Missing(method, split, fold, f"unreadable: {exc}"))
                    continue
                for key, value in current.items():
                    if value is not None and stored.get(key) != value:
                        out.append(
                            Missing(method, split, fold, f"{key} hash differs (stored {stored.get(key)}, now {value})")
                        )
                        break
    return out


__all__ = [
    "DEFAULT_TOP",
    "FORMAT",
    "Missing",
    "PairRow",
    "ResultFile",
    "ResultMeta",
    "config_hash",
    "load_result",
    "load_results",
    "machine_info",
    "make_row",
    "missing",
    "result_path",
    "save_result",
]

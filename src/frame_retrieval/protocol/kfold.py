"""The k-fold protocol for small real sets (issue 5): k folds by house, each an ordinary fixed-split protocol.

A k-fold protocol folder holds::

    kfold.json        # kind "kfold": folds, seed, memory root + hash, house -> fold assignment, per-fold
                      # dropped attributes / compositions, the evaluated compositions and their table
    fold0/ ... foldK-1/   # one ordinary protocol folder per fold (protocol.json kind "fixed_split", ...)

Rules (deterministic for a seed; docs/real-data.md explains the choices):

1. **Folds.** Sorted house ids are shuffled with ``random.Random("frame-kfold:<seed>")`` and dealt round robin into
   ``folds`` groups (sizes differ by at most one; 10 houses, 5 folds -> 2 test houses per fold). Fold ``k`` tests
   on group ``k``; its validation houses are the first ``val_scenes`` houses of the groups that follow (``k+1``,
   ``k+2``, ... cyclically); every other house trains. Every house is a test house of exactly one fold.
2. **Training pool** per fold: train-house objects whose asset occurs in no validation or test house of that fold.
3. **Attributes** with fewer than ``min_positives`` (:data:`frame_retrieval.vocab.MIN_POSITIVES`) known positives
   in the fold's training pool are dropped for that fold (listed with their counts), and so is every composition
   that requires one (listed with the reason): no method could learn or be scored fairly on them.
4. **Compositions.** There is no seen/unseen split with ten houses: every remaining composition gives training
   units (training pool), validation pairs and test pairs, so learned baselines train on every composition's
   training units from the training houses and all compositions are asked on the test houses. In a fold's
   ``compositions.json`` every composition is therefore ``"unseen": false`` (it is trained on); the paper's flag is
   kept as ``"paper_unseen"``. A composition is *evaluated* in a fold when it has >= 1 answerable test pair.
5. **Tables.** ``headline``: every required attribute is in a completely labelled family (fine and super
   categories, sizes); ``material``: it requires a ``mat_*`` attribute (three-valued labels from product names)
   and otherwise only complete families; ``other``: anything else (roughness, metallic, articulatable: never
   labelled on hssd-mini, so always dropped there).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from frame_retrieval.memory.db import location_key
from frame_retrieval.memory.model import Scene
from frame_retrieval.protocol.build import (
    RULES,
    SceneInfo,
    _json_scalar_items,
    _protocol_hash,
    build_pairs,
    protocol_counts,
    protocol_meta,
    scene_infos,
    train_pool_masks,
)
from frame_retrieval.protocol.model import (
    SPLITS,
    Pair,
    Protocol,
    ProtocolError,
    _dumps,
    _write_atomic,
)
from frame_retrieval.protocol.paraphrase import generate_all_query_forms, head_noun
from frame_retrieval.vocab import ATTRIBUTE_INDEX, ATTRIBUTES, COMPOSITIONS, FAMILY_OF, MIN_POSITIVES, Composition

logger = logging.getLogger(__name__)

KFOLD_KIND: Final[str] = "kfold"
KFOLD_FILE: Final[str] = "kfold.json"
KFOLD_FORMAT: Final[str] = "frame-kfold-protocol"
KFOLD_VERSION: Final[int] = 1
DEFAULT_FOLDS: Final[int] = 5
DEFAULT_VAL_SCENES: Final[int] = 1
#: Families every object of a real import labels completely (hssd-mini: from the category label and size_xyz).
COMPLETE_FAMILIES: Final[tuple[str, ...]] = ("fine_category", "super_category", "size")
TABLES: Final[tuple[str, ...]] = ("headline", "material", "other")

KFOLD_RULES: Final[dict[str, str]] = {
    "folds": "sorted house ids shuffled by random.Random('frame-kfold:<seed>') and dealt round robin into k groups; "
    "fold k tests on group k",
    "val": "the first val_scenes houses of the groups after k (cyclically) validate; all other houses train",
    "train_pool": RULES["train_pool"] + " (per fold)",
    "dropped_attributes": "attributes with < min_positives known positives in the fold's training pool; "
    "compositions requiring one are dropped too",
    "compositions": "no seen/unseen split: every remaining composition gives training units, val pairs and test "
    "pairs; evaluated = >= 1 answerable test pair",
    "tables": "headline = all attributes in fine_category/super_category/size; material = a mat_* attribute and "
    "otherwise complete families; other = the rest",
    "target": RULES["target"],
    "near_miss": RULES["near_miss"],
    "unknown": RULES["unknown"] + "; excluded from the ranking at evaluation",
}


def composition_table(composition: Composition) -> str:
    """``"headline"``, ``"material"`` or ``"other"`` (see the module docstring, rule 5)."""
    fams = {FAMILY_OF[a] for a in composition.attributes}
    rest = fams - {"material"}
    if not rest <= set(COMPLETE_FAMILIES):
        return "other"
    return "material" if "material" in fams else "headline"


def assign_folds(scene_ids: Iterable[str], folds: int, seed: int) -> list[list[str]]:
    """Deal the houses into ``folds`` groups (rule 1); returns ``folds`` sorted lists of house ids."""
    ids = sorted(set(scene_ids))
    if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
        raise ProtocolError(f"--folds must be an integer >= 2; got {folds!r}.")
    if len(ids) < folds + 2:
        raise ProtocolError(
            f"{len(ids)} houses are too few for {folds} folds: each fold needs test houses plus at least one "
            f"validation and one training house. Use --folds {max(2, len(ids) - 2)} or fewer, or more houses."
        )
    order = list(ids)
    random.Random(f"frame-kfold:{seed}").shuffle(order)
    groups: list[list[str]] = [[] for _ in range(folds)]
    for i, sid in enumerate(order):
        groups[i % folds].append(sid)
    return [sorted(g) for g in groups]


def fold_splits(groups: Sequence[Sequence[str]], fold: int, val_scenes: int = DEFAULT_VAL_SCENES) -> dict[str, list[str]]:
    """Train / val / test house ids of fold ``fold`` (rule 1), each sorted."""
    k = len(groups)
    test = sorted(groups[fold])
    rest = [s for j in range(1, k) for s in groups[(fold + j) % k]]
    if val_scenes < 1 or val_scenes >= len(rest):
        raise ProtocolError(
            f"val_scenes={val_scenes} must be >= 1 and leave at least one training house ({len(rest)} houses are "
            f"not in fold {fold}'s test group)."
        )
    return {"train": sorted(rest[val_scenes:]), "val": sorted(rest[:val_scenes]), "test": test}


@dataclass
class KFoldProtocol:
    """A k-fold protocol: its ``kfold.json`` content and one :class:`Protocol` per fold.

    Attributes:
        meta: the content of ``kfold.json``.
        folds: fold ``k`` -> its protocol (loaded lazily from ``root/fold<k>`` when read from disk).
        root: the folder it was loaded from / saved to.
    """

    meta: dict[str, Any]
    folds: list[Protocol | None]
    root: Path | None = None

    @property
    def n_folds(self) -> int:
        return int(self.meta["folds"])

    @property
    def memory_root(self) -> Path | str | None:
        from frame_retrieval.memory.db import memory_location

        root = self.meta["memory"].get("root")
        return memory_location(root) if root else None

    def fold_dir(self, k: int) -> Path:
        """The folder of fold ``k`` (only for a saved / loaded protocol)."""
        if self.root is None:
            raise ProtocolError("This k-fold protocol has not been saved; call .save(out) first.")
        return self.root / self.meta["fold_dirs"][k]

    def fold(self, k: int) -> Protocol:
        """The protocol of fold ``k``."""
        if not 0 <= k < self.n_folds:
            raise IndexError(f"Fold {k} does not exist; this protocol has folds 0..{self.n_folds - 1}.")
        p = self.folds[k]
        if p is None:
            p = Protocol.load(self.fold_dir(k))
            self.folds[k] = p
        return p

    def compositions(self, table: str) -> list[str]:
        """Composition names evaluated (>= 1 test pair) in at least one fold, of ``table`` (headline/material/other)."""
        if table not in TABLES:
            raise ValueError(f"Unknown table {table!r}; allowed: {', '.join(TABLES)}.")
        return list(self.meta["evaluated_compositions"][table])

    def save(self, out: str | Path) -> Path:
        """Write ``kfold.json`` and ``fold<k>/`` into ``out`` (atomically per file); returns ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if (out / "protocol.json").exists():
            raise ProtocolError(
                f"{out} holds a fixed-split protocol (protocol.json); write the k-fold protocol into another folder."
            )
        for k, p in enumerate(self.folds):
            if p is None:
                raise ProtocolError(f"Fold {k} is not loaded; load every fold before saving elsewhere.")
            p.save(out / self.meta["fold_dirs"][k])
        _write_atomic(out / KFOLD_FILE, _dumps(self.meta))
        self.root = out
        logger.info("wrote k-fold protocol to %s", out)
        return out

    @classmethod
    def load(cls, directory: str | Path) -> KFoldProtocol:
        """Read ``kfold.json`` (folds are loaded on first use); raises :class:`ProtocolError` when broken."""
        d = Path(directory)
        path = d / KFOLD_FILE
        if not path.is_file():
            raise ProtocolError(
                f"{d} is not a k-fold protocol (no {KFOLD_FILE}). Build one with: "
                "frame protocol build --memory DIR --folds 5 --out DIR"
            )
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as e:
            raise ProtocolError(f"{path}: cannot be read ({e}); rebuild the k-fold protocol.") from None
        if not isinstance(meta, dict) or meta.get("format") != KFOLD_FORMAT or meta.get("kind") != KFOLD_KIND:
            raise ProtocolError(f"{path}: expected format {KFOLD_FORMAT!r} and kind {KFOLD_KIND!r}; rebuild it.")
        if meta.get("version") != KFOLD_VERSION:
            raise ProtocolError(f"{path}: version {meta.get('version')!r}, this code reads {KFOLD_VERSION}; rebuild it.")
        need = ("folds", "seed", "memory", "assignment", "fold_dirs", "per_fold", "evaluated_compositions")
        missing = [k for k in need if k not in meta]
        if missing:
            raise ProtocolError(f"{path}: missing field(s) {', '.join(missing)}; rebuild it.")
        absent = [f for f in meta["fold_dirs"] if not (d / f / "protocol.json").is_file()]
        if absent:
            raise ProtocolError(f"{path}: fold folder(s) {', '.join(absent)} missing or incomplete; rebuild it.")
        return cls(meta=meta, folds=[None] * int(meta["folds"]), root=d)


def is_kfold_protocol(directory: str | Path) -> bool:
    """True when ``directory`` holds a ``kfold.json``."""
    return (Path(directory) / KFOLD_FILE).is_file()


def _pool_positives(infos: dict[str, SceneInfo], pools: dict[str, np.ndarray]) -> np.ndarray:
    """``[47]`` known positives over the training pool."""
    total = np.zeros(len(ATTRIBUTES), dtype=np.int64)
    for sid, mask in pools.items():
        total += (infos[sid].labels[mask] == 1).sum(axis=0)
    return total


def _fold_protocol(
    infos: dict[str, SceneInfo],
    splits: dict[str, list[str]],
    fold: int,
    folds: int,
    seed: int,
    compositions: Sequence[Composition],
    min_positives: int,
    memory: dict[str, Any],
) -> tuple[Protocol, dict[str, Any]]:
    pools = train_pool_masks(infos, splits)
    n_pos = _pool_positives(infos, pools)
    dropped_attrs = {a: int(n_pos[ATTRIBUTE_INDEX[a]]) for a in ATTRIBUTES if n_pos[ATTRIBUTE_INDEX[a]] < min_positives}
    kept: list[Composition] = []
    dropped_comps: dict[str, str] = {}
    for c in compositions:
        bad = [a for a in c.attributes if a in dropped_attrs]
        if bad:
            dropped_comps[c.name] = "needs " + ", ".join(
                f"{a} ({dropped_attrs[a]} positives in the training pool < {min_positives})" for a in bad
            )
        else:
            kept.append(c)
    forms = generate_all_query_forms(tuple(kept))
    qids = {name: [f.query_id for f in fs] for name, fs in forms.items()}
    as_seen = [dataclasses.replace(c, unseen=False) for c in kept]
    as_unseen = [dataclasses.replace(c, unseen=True) for c in kept]
    # build_pairs gives train/val pairs for "seen" and test pairs for "unseen" compositions: ask it twice.
    pairs: list[Pair] = [p for p in build_pairs(infos, splits, pools, as_seen, qids) if p.split != "test"]
    pairs += [p for p in build_pairs(infos, splits, pools, as_unseen, qids) if p.split == "test"]
    evaluated = sorted({p.composition for p in pairs if p.split == "test"})
    for c in kept:
        if c.name not in evaluated:
            dropped_comps.setdefault(c.name, "no answerable pair (no target) in the test houses")
    comps_json = [
        {
            "name": c.name,
            "class": c.cls,
            "attributes": list(c.attributes),
            "unseen": False,
            "paper_unseen": c.unseen,
            "head_noun": head_noun(c).text,
            "splits": list(SPLITS),
            "table": composition_table(c),
            "evaluated": c.name in evaluated,
        }
        for c in kept
    ]
    counts = protocol_counts(infos, splits, pools, pairs, forms, [],
                             {"seen": len(kept), "unseen": 0, "evaluated": len(evaluated)})
    kinfo = {
        "fold": fold,
        "folds": folds,
        "dropped_attributes": dropped_attrs,
        "dropped_compositions": dropped_comps,
        "evaluated_compositions": evaluated,
        "min_positives": min_positives,
    }
    meta = protocol_meta(seed, memory, 0, splits, infos, pools, counts, KFOLD_RULES, kfold=kinfo)
    meta["hash"] = _protocol_hash(meta, pairs, forms)
    summary = {
        "fold": fold,
        "dir": f"fold{fold}",
        "splits": splits,
        "hash": meta["hash"],
        "train_pool_objects": counts["train_pool_objects"],
        "train_pool_removed_objects": counts["train_pool_removed_objects"],
        "dropped_attributes": dropped_attrs,
        "dropped_compositions": dropped_comps,
        "evaluated_compositions": {t: [c for c in evaluated if composition_table(_by_name(kept, c)) == t]
                                   for t in TABLES},
        "test_pairs": counts["query_scene_pairs"]["test"],
        "val_pairs": counts["query_scene_pairs"]["val"],
        "train_units": counts["combinations"]["train"],
    }
    return Protocol(meta=meta, compositions=comps_json, all_pairs=pairs, queries=forms), summary


def _by_name(comps: Sequence[Composition], name: str) -> Composition:
    return next(c for c in comps if c.name == name)


def build_kfold_protocol_from_scenes(
    scenes: Iterable[Scene | SceneInfo],
    folds: int = DEFAULT_FOLDS,
    seed: int = 0,
    *,
    val_scenes: int = DEFAULT_VAL_SCENES,
    min_positives: int = MIN_POSITIVES,
    compositions: Sequence[Composition] = COMPOSITIONS,
    memory_root: str | Path | None = None,
    memory_hash: str | None = None,
    memory_meta: dict[str, Any] | None = None,
) -> KFoldProtocol:
    """Build the k-fold protocol from labelled scenes (nothing is written; call ``.save(out)``).

    Args:
        scenes: the scene memories (or their :class:`SceneInfo`), labels ``[n_objects, 47]`` three-valued.
        folds: number of folds (test groups of houses).
        seed: the fold-assignment seed.
        val_scenes: validation houses per fold.
        min_positives: the per-fold positive threshold of an attribute in the training pool.
        compositions: the candidate compositions (default: the paper's 60).
        memory_root, memory_hash, memory_meta: provenance recorded in ``kfold.json`` and every fold.
    """
    infos = scene_infos(scenes, seed)
    groups = assign_folds(infos, folds, seed)
    memory_meta = dict(memory_meta or {})
    memory = {
        "root": location_key(memory_root) if memory_root is not None else None,
        "content_hash": memory_hash,
        "synthetic": bool(memory_meta.get("synthetic", False)) or any(i.synthetic for i in infos.values()),
        "meta": _json_scalar_items(memory_meta),
    }
    protos: list[Protocol | None] = []
    per_fold: list[dict[str, Any]] = []
    for k in range(folds):
        splits = fold_splits(groups, k, val_scenes)
        p, summary = _fold_protocol(infos, splits, k, folds, seed, compositions, min_positives, memory)
        protos.append(p)
        per_fold.append(summary)
    evaluated: dict[str, list[str]] = {}
    order = [c.name for c in compositions]
    for t in TABLES:
        names = {c for f in per_fold for c in f["evaluated_compositions"][t]}
        evaluated[t] = [n for n in order if n in names]
    meta: dict[str, Any] = {
        "format": KFOLD_FORMAT,
        "version": KFOLD_VERSION,
        "kind": KFOLD_KIND,
        "folds": folds,
        "seed": seed,
        "val_scenes": val_scenes,
        "min_positives": min_positives,
        "memory": memory,
        "houses": len(infos),
        "assignment": groups,
        "fold_dirs": [f"fold{k}" for k in range(folds)],
        "complete_families": list(COMPLETE_FAMILIES),
        "evaluated_compositions": evaluated,
        "per_fold": per_fold,
        "rules": dict(KFOLD_RULES),
    }
    h = hashlib.sha256(json.dumps([f["hash"] for f in per_fold] + [groups], sort_keys=True).encode())
    meta["hash"] = h.hexdigest()[:16]
    logger.info(
        "k-fold protocol: %d folds over %d houses; evaluated compositions: %d headline, %d material",
        folds, len(infos), len(evaluated["headline"]), len(evaluated["material"]),
    )
    return KFoldProtocol(meta=meta, folds=protos)


def build_kfold_protocol(
    memory_root: str | Path, out: str | Path, folds: int = DEFAULT_FOLDS, seed: int = 0, **kwargs: Any
) -> Path:
    """Build the k-fold protocol from a memory root and write it to ``out``; returns ``out``.

    ``kwargs`` go to :func:`build_kfold_protocol_from_scenes` (``val_scenes``, ``min_positives``, ``compositions``).
    """
    from frame_retrieval.memory.db import is_postgres_location, memory_location, open_reader

    root = memory_location(memory_root)
    if not is_postgres_location(str(root)) and not Path(root).exists():
        raise ProtocolError(
            f"{root} is not a memory (nothing there). Import one first: frame import hssd-mini --scenes DIR "
            "--captions FILE --out DIR"
        )
    store = open_reader(root)
    if not store.scene_ids():
        raise ProtocolError(f"Memory root {root} holds no scenes.")
    from frame_retrieval._progress import progress_iter

    infos = [
        SceneInfo.from_scene(sc)
        for sc in progress_iter(store.iter_scenes(), "protocol build: reading scenes", "scene", total=len(store),
                                 leave=True)
    ]
    kp = build_kfold_protocol_from_scenes(
        infos, folds, seed, memory_root=root, memory_hash=store.content_hash(), memory_meta=store.meta, **kwargs
    )
    return kp.save(out)


__all__ = [
    "COMPLETE_FAMILIES",
    "DEFAULT_FOLDS",
    "DEFAULT_VAL_SCENES",
    "KFOLD_FILE",
    "KFOLD_KIND",
    "KFoldProtocol",
    "assign_folds",
    "build_kfold_protocol",
    "build_kfold_protocol_from_scenes",
    "composition_table",
    "fold_splits",
    "is_kfold_protocol",
]

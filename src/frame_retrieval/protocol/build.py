"""Building the protocol from labelled scene memories (paper section 3).

Steps (all deterministic for a seed):

1. **Scene split** (:func:`split_sizes`, :func:`split_scenes`): 117/25/26 for 168 scenes; for other sizes
   ``n_val = max(1, round_half_up(n * 25 / 168))``, ``n_test = max(1, round_half_up(n * 26 / 168))``,
   ``n_train = n - n_val - n_test``. Scene ids are sorted, then shuffled with ``random.Random("frame-protocol:
   <seed>:<attempt>")``. A split is accepted only when every attribute of every unseen composition is a known
   positive of at least one object of the *training pool* (hence of the train scenes) and of at least one object
   of the validation scenes; otherwise the next attempt is tried (at most ``max_attempts``), and the attempt used is
   recorded. An attribute positive in fewer than two scenes can never satisfy this and fails at once.
2. **Asset-disjoint training pool**: the train-scene objects whose ``asset_id`` occurs in no val or test scene.
3. **Compositions**: seen (43) for train and val, unseen (17) for test, from :data:`frame_retrieval.vocab.COMPOSITIONS`.
4. **Combinations** (:func:`classify_objects`): for each scene of a split and each composition of that split,
   targets (every required attribute a known positive), near-misses (all but one required attribute positive and
   the remaining one a known *negative*), unknown (no required attribute negative, at least one unknown). A
   combination is kept only with >= 1 target; train combinations use only training-pool objects.
5. **Query forms**: 10 per composition from :mod:`frame_retrieval.protocol.paraphrase`; every val/test
   combination asks all 10, so it counts as 10 query-scene pairs (the paper's count).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import random
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from frame_retrieval.memory.db import location_key
from frame_retrieval.memory.model import Scene
from frame_retrieval.protocol.model import (
    FORMATS,
    PROTOCOL_KIND,
    PROTOCOL_VERSION,
    SPLITS,
    Pair,
    Protocol,
    ProtocolError,
)
from frame_retrieval.protocol.paraphrase import N_FORMS, generate_all_query_forms, head_noun
from frame_retrieval.vocab import ATTRIBUTE_INDEX, COMPOSITIONS, Composition

logger = logging.getLogger(__name__)

#: The paper's split of its 168 HSSD scenes.
PAPER_SPLIT: Final[tuple[int, int, int]] = (117, 25, 26)
DEFAULT_MAX_ATTEMPTS: Final[int] = 500

RULES: Final[dict[str, str]] = {
    "split_sizes": "168 scenes -> 117/25/26; else n_val = max(1, floor(n*25/168 + 0.5)), "
    "n_test = max(1, floor(n*26/168 + 0.5)), n_train = n - n_val - n_test",
    "split_shuffle": "sorted scene ids shuffled by random.Random('frame-protocol:<seed>:<attempt>'); first n_train "
    "train, next n_val val, rest test; the first attempt meeting the unseen-attribute constraint is used",
    "unseen_constraint": "every attribute of every unseen composition is a known positive of >= 1 train-scene "
    "object and >= 1 validation-scene object",
    "train_pool": "train-scene objects whose asset_id occurs in no val or test scene",
    "target": "every required attribute a known positive",
    "near_miss": "all but one required attribute a known positive, the remaining one a known negative (none for C1)",
    "unknown": "no required attribute a known negative and at least one unknown (target status undetermined)",
    "kept": "a composition-scene combination is kept only with >= 1 target (train: >= 1 target in the pool)",
    "pairs": "each kept val/test combination x its 10 query forms = 10 query-scene pairs",
}


@dataclass(frozen=True)
class SceneInfo:
    """What the protocol needs of one scene.

    Attributes:
        scene_id: the scene id.
        object_ids: ``[n_objects]`` object ids, scene order.
        asset_ids: ``[n_objects]`` asset ids.
        labels: ``[n_objects, 47]`` int8, 1 positive / 0 negative / -1 unknown (vocabulary order).
        n_rooms: the number of rooms (``len(scene.rooms)``, else distinct object rooms).
        synthetic: True when the scene's meta says it is from the embedded world.
    """

    scene_id: str
    object_ids: tuple[str, ...]
    asset_ids: tuple[str, ...]
    labels: np.ndarray
    n_rooms: int
    synthetic: bool = False

    @classmethod
    def from_scene(cls, scene: Scene) -> SceneInfo:
        n_rooms = len(scene.rooms) if scene.rooms else len({o.room for o in scene.objects if o.room})
        return cls(
            scene_id=scene.scene_id,
            object_ids=tuple(o.object_id for o in scene.objects),
            asset_ids=tuple(o.asset_id for o in scene.objects),
            labels=scene.label_matrix(),
            n_rooms=n_rooms,
            synthetic=bool(scene.meta.get("synthetic", False)),
        )

    @property
    def n_objects(self) -> int:
        return len(self.object_ids)


def split_sizes(n_scenes: int) -> tuple[int, int, int]:
    """(n_train, n_val, n_test) for ``n_scenes`` scenes: 117/25/26 at 168, proportional (round half up) otherwise."""
    if isinstance(n_scenes, bool) or not isinstance(n_scenes, int) or n_scenes < 3:
        raise ProtocolError(f"A protocol needs at least 3 scenes (one per split); got {n_scenes!r}.")
    total = sum(PAPER_SPLIT)
    n_val = max(1, math.floor(n_scenes * PAPER_SPLIT[1] / total + 0.5))
    n_test = max(1, math.floor(n_scenes * PAPER_SPLIT[2] / total + 0.5))
    n_train = n_scenes - n_val - n_test
    if n_train < 1:
        raise ProtocolError(f"{n_scenes} scenes leave no training scene after {n_val} val and {n_test} test scenes.")
    return n_train, n_val, n_test


def _positive_attrs(labels: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """``[47]`` bool: attribute is a known positive of at least one (masked) object."""
    rows = labels if mask is None else labels[mask]
    if rows.shape[0] == 0:
        return np.zeros(labels.shape[1], dtype=bool)
    return np.asarray((rows == 1).any(axis=0))


def train_pool_masks(infos: dict[str, SceneInfo], splits: dict[str, list[str]]) -> dict[str, np.ndarray]:
    """train scene id -> ``[n_objects]`` bool mask of the asset-disjoint training pool."""
    eval_assets = {a for sp in ("val", "test") for s in splits[sp] for a in infos[s].asset_ids}
    return {s: np.array([a not in eval_assets for a in infos[s].asset_ids], dtype=bool) for s in splits["train"]}


def split_scenes(
    infos: dict[str, SceneInfo],
    seed: int,
    compositions: Sequence[Composition] = COMPOSITIONS,
    sizes: tuple[int, int, int] | None = None,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
) -> tuple[dict[str, list[str]], int]:
    """Seeded scene split meeting the unseen-attribute constraint; returns (split -> sorted scene ids, attempt).

    Raises:
        ProtocolError: when an unseen attribute occurs in fewer than two scenes, or no attempt satisfies the
            constraint within ``max_attempts`` (the message lists the attributes that failed most).
    """
    ids = sorted(infos)
    n_train, n_val, n_test = sizes if sizes is not None else split_sizes(len(ids))
    if n_train + n_val + n_test != len(ids) or min(n_train, n_val, n_test) < 1:
        raise ProtocolError(
            f"Split sizes {(n_train, n_val, n_test)} must be >= 1 each and sum to the {len(ids)} scenes."
        )
    required = sorted({a for c in compositions if c.unseen for a in c.attributes}, key=ATTRIBUTE_INDEX.__getitem__)
    cols = np.array([ATTRIBUTE_INDEX[a] for a in required], dtype=np.int64)
    scene_has = {s: _positive_attrs(infos[s].labels)[cols] for s in ids}
    n_scenes_with = np.sum([scene_has[s] for s in ids], axis=0) if ids else np.zeros(len(cols))
    rare = [f"{a} ({int(n)} scene(s))" for a, n in zip(required, n_scenes_with, strict=True) if n < 2]
    if rare:
        raise ProtocolError(
            "Every attribute of an unseen composition must occur in both train and validation scenes, but these are "
            f"known positives in fewer than two scenes: {', '.join(rare)}. Use a larger or fully labelled memory."
        )
    failures = np.zeros(len(cols), dtype=np.int64)
    for attempt in range(max_attempts):
        order = list(ids)
        random.Random(f"frame-protocol:{seed}:{attempt}").shuffle(order)
        splits = {
            "train": sorted(order[:n_train]),
            "val": sorted(order[n_train : n_train + n_val]),
            "test": sorted(order[n_train + n_val :]),
        }
        in_train = np.zeros(len(cols), dtype=bool)
        for s in splits["train"]:
            in_train |= scene_has[s]
        in_val = np.zeros(len(cols), dtype=bool)
        for s in splits["val"]:
            in_val |= scene_has[s]
        ok = in_train & in_val
        if ok.all():
            if attempt:
                logger.info("scene split: attempt %d met the unseen-attribute constraint", attempt)
            return splits, attempt
        failures += ~ok
    worst = sorted(zip(required, failures.tolist(), strict=True), key=lambda x: -x[1])[:5]
    raise ProtocolError(
        f"No seeded split in {max_attempts} attempts puts every unseen-composition attribute in both the train "
        f"and the validation scenes; most often missing: {', '.join(f'{a} ({n}x)' for a, n in worst)}. "
        "Try another --seed, or use a larger memory."
    )


def classify_objects(labels: np.ndarray, composition: Composition) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target / near-miss / unknown masks of a composition over ``labels`` ``[n_objects, 47]`` (1/0/-1).

    Returns three ``[n_objects]`` bool masks (disjoint):
        targets: every required attribute is a known positive;
        near_misses: all but one required attribute positive, the remaining one a known negative (all False for C1);
        unknown: no required attribute negative and at least one unknown.
    """
    cols = [ATTRIBUTE_INDEX[a] for a in composition.attributes]
    sub = labels[:, cols]
    k = len(cols)
    n_pos = (sub == 1).sum(axis=1)
    n_neg = (sub == 0).sum(axis=1)
    targets = n_pos == k
    near = (n_pos == k - 1) & (n_neg == 1) if k >= 2 else np.zeros(labels.shape[0], dtype=bool)
    unknown = (n_neg == 0) & (n_pos < k)
    return targets, near, unknown


def build_pairs(
    infos: dict[str, SceneInfo],
    splits: dict[str, list[str]],
    pools: dict[str, np.ndarray],
    compositions: Sequence[Composition],
    query_ids: dict[str, list[str]],
) -> list[Pair]:
    """Every kept combination: train and val with the seen compositions, test with the unseen ones."""
    out: list[Pair] = []
    for split in SPLITS:
        comps = [c for c in compositions if c.unseen == (split == "test")]
        for sid in splits[split]:
            info = infos[sid]
            mask = pools[sid] if split == "train" else np.ones(info.n_objects, dtype=bool)
            ids = np.array(info.object_ids, dtype=object)[mask]
            labels = info.labels[mask]
            for comp in comps:
                t, nm, un = classify_objects(labels, comp)
                if not t.any():
                    continue
                out.append(
                    Pair(
                        split=split,
                        scene_id=sid,
                        composition=comp.name,
                        cls=comp.cls,
                        targets=tuple(str(x) for x in ids[t]),
                        near_misses=tuple(str(x) for x in ids[nm]),
                        unknown=tuple(str(x) for x in ids[un]),
                        query_ids=tuple(query_ids[comp.name]),
                    )
                )
    return out


def _json_scalar_items(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if isinstance(v, str | int | float | bool) or v is None}


def protocol_meta(
    seed: int,
    memory: dict[str, Any],
    attempt: int,
    splits: dict[str, list[str]],
    infos: dict[str, SceneInfo],
    pools: dict[str, np.ndarray],
    counts: dict[str, Any],
    rules: Mapping[str, Any],
    **extra: Any,
) -> dict[str, Any]:
    """The content of ``protocol.json`` (without its ``hash``), shared by the fixed-split and k-fold builders."""
    meta: dict[str, Any] = {
        "format": FORMATS["protocol.json"],
        "version": PROTOCOL_VERSION,
        "kind": PROTOCOL_KIND,
        "seed": seed,
        "memory": memory,
        "split_attempt": attempt,
        "splits": splits,
        "train_pool": {
            s: [o for o, keep in zip(infos[s].object_ids, pools[s], strict=True) if keep] for s in splits["train"]
        },
        "scenes": {s: {"n_objects": infos[s].n_objects, "n_rooms": infos[s].n_rooms} for s in sorted(infos)},
        "counts": counts,
        "n_query_forms": N_FORMS,
        "rules": dict(rules),
    }
    meta.update(extra)
    return meta


def scene_infos(scenes: Iterable[Scene | SceneInfo], seed: object) -> dict[str, SceneInfo]:
    """Check the seed and summarise the scenes (scene id -> :class:`SceneInfo`; ids must be unique)."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ProtocolError(f"seed must be an integer; got {seed!r}.")
    infos: dict[str, SceneInfo] = {}
    for sc in scenes:
        info = sc if isinstance(sc, SceneInfo) else SceneInfo.from_scene(sc)
        if info.scene_id in infos:
            raise ProtocolError(f"Scene id {info.scene_id!r} occurs twice; scene ids must be unique.")
        infos[info.scene_id] = info
    return infos


def protocol_counts(
    infos: dict[str, SceneInfo],
    splits: dict[str, list[str]],
    pools: dict[str, np.ndarray],
    pairs: list[Pair],
    forms: dict[str, Any],
    missing_from_pool: list[str],
    compositions: dict[str, int],
) -> dict[str, Any]:
    """The ``counts`` of ``protocol.json`` (fixed-split and k-fold protocols alike): scenes, objects, the
    asset-disjoint pool, the unseen attributes missing from it, ``compositions`` as given, pairs, query forms."""
    train_objects = sum(infos[s].n_objects for s in splits["train"])
    pool_objects = int(sum(int(m.sum()) for m in pools.values()))
    removed_assets = {
        a for s in splits["train"] for a, keep in zip(infos[s].asset_ids, pools[s], strict=True) if not keep
    }
    return {
        "scenes": {sp: len(splits[sp]) for sp in SPLITS},
        "objects": {sp: sum(infos[s].n_objects for s in splits[sp]) for sp in SPLITS},
        "train_pool_objects": pool_objects,
        "train_pool_removed_objects": train_objects - pool_objects,
        "train_pool_removed_share": round((train_objects - pool_objects) / train_objects, 6) if train_objects else 0.0,
        "train_pool_removed_assets": len(removed_assets),
        "unseen_attributes_missing_from_pool": missing_from_pool,
        "compositions": compositions,
        "combinations": {sp: sum(p.split == sp for p in pairs) for sp in SPLITS},
        "query_scene_pairs": {sp: sum(p.n_pairs for p in pairs if p.split == sp) for sp in ("val", "test")},
        "query_forms": sum(len(f) for f in forms.values()),
    }


def _unseen_missing_from_pool(
    infos: dict[str, SceneInfo], splits: dict[str, list[str]], pools: dict[str, np.ndarray],
    compositions: Sequence[Composition],
) -> list[str]:
    """The unseen compositions' attributes with no positive in the training pool (warned about)."""
    unseen_attrs = sorted({a for c in compositions if c.unseen for a in c.attributes}, key=ATTRIBUTE_INDEX.__getitem__)
    in_pool = np.zeros(len(ATTRIBUTE_INDEX), dtype=bool)
    for sid in splits["train"]:
        in_pool |= _positive_attrs(infos[sid].labels, pools[sid])
    missing_pool = [a for a in unseen_attrs if not in_pool[ATTRIBUTE_INDEX[a]]]
    if missing_pool:
        logger.warning(
            "unseen-composition attributes with no positive in the asset-disjoint training pool: %s", missing_pool
        )
    return missing_pool


def build_protocol_from_scenes(
    scenes: Iterable[Scene | SceneInfo],
    seed: int = 0,
    *,
    compositions: Sequence[Composition] = COMPOSITIONS,
    sizes: tuple[int, int, int] | None = None,
    memory_root: str | Path | None = None,
    memory_hash: str | None = None,
    memory_meta: dict[str, Any] | None = None,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
) -> Protocol:
    """Build the protocol from labelled scenes (store-agnostic). Nothing is written; call ``.save(out)``.

    Args:
        scenes: the scene memories (or their :class:`SceneInfo`); labels ``Scene.label_matrix()`` ``[n, 47]``.
        seed: the split seed.
        compositions: the compositions (default: the paper's 60).
        sizes: (n_train, n_val, n_test) instead of the proportional default.
        memory_root, memory_hash, memory_meta: provenance recorded in ``protocol.json``.
        max_attempts: seeded shuffles tried for the unseen-attribute constraint.
    """
    infos = scene_infos(scenes, seed)
    splits, attempt = split_scenes(infos, seed, compositions, sizes, max_attempts)
    pools = train_pool_masks(infos, splits)
    forms = generate_all_query_forms(tuple(compositions))
    qids = {name: [f.query_id for f in fs] for name, fs in forms.items()}
    pairs = build_pairs(infos, splits, pools, compositions, qids)

    missing = _unseen_missing_from_pool(infos, splits, pools, compositions)
    counts = protocol_counts(infos, splits, pools, pairs, forms, missing, {
        "seen": sum(not c.unseen for c in compositions),
        "unseen": sum(c.unseen for c in compositions),
    })
    memory_meta = dict(memory_meta or {})
    synthetic = bool(memory_meta.get("synthetic", False)) or any(i.synthetic for i in infos.values())
    memory = {
        "root": location_key(memory_root) if memory_root is not None else None,
        "content_hash": memory_hash,
        "synthetic": synthetic,
        "meta": _json_scalar_items(memory_meta),
    }
    comps_json = [
        {
            "name": c.name,
            "class": c.cls,
            "attributes": list(c.attributes),
            "unseen": c.unseen,
            "head_noun": head_noun(c).text,
            "splits": ["test"] if c.unseen else ["train", "val"],
        }
        for c in compositions
    ]
    meta = protocol_meta(seed, memory, attempt, splits, infos, pools, counts, RULES)
    meta["hash"] = _protocol_hash(meta, pairs, forms)
    logger.info(
        "protocol: %d/%d/%d scenes, %d val pairs, %d test pairs, pool removes %d of %d train objects",
        *(counts["scenes"][s] for s in SPLITS),
        counts["query_scene_pairs"]["val"],
        counts["query_scene_pairs"]["test"],
        counts["train_pool_removed_objects"],
        counts["objects"]["train"],
    )
    return Protocol(meta=meta, compositions=comps_json, all_pairs=pairs, queries=forms)


def _protocol_hash(meta: dict[str, Any], pairs: list[Pair], forms: dict[str, Any]) -> str:
    h = hashlib.sha256()
    h.update(json.dumps({k: meta[k] for k in ("splits", "train_pool")}, sort_keys=True).encode())
    for p in pairs:
        h.update(json.dumps(p.to_json(), sort_keys=True).encode())
    h.update(json.dumps({k: [f.to_json() for f in v] for k, v in forms.items()}, sort_keys=True).encode())
    return h.hexdigest()[:16]


def _open_store(memory_root: str | Path) -> Any:
    from frame_retrieval.memory.db import is_postgres_location, open_reader

    if not is_postgres_location(str(memory_root)) and not Path(memory_root).exists():
        raise ProtocolError(
            f"Memory root {str(memory_root)!r} does not exist. Build a world first: frame world build --size small "
            "--out DIR (or point at an SQLite memory file or a postgresql:// URL)"
        )
    return open_reader(memory_root)


def build_protocol(memory_root: str | Path, out: str | Path, seed: int = 0, **kwargs: Any) -> Path:
    """Build the protocol from a scene memory (a world dir, a memory folder, an SQLite file or a ``postgresql://``
    URL: see :func:`frame_retrieval.memory.db.open_store`) and write it to ``out``; returns ``out``.

    ``kwargs`` go to :func:`build_protocol_from_scenes` (``sizes``, ``max_attempts``, ``compositions``).
    """
    from frame_retrieval.memory.db import memory_location

    root = memory_location(memory_root)
    from frame_retrieval._progress import progress_iter

    store = _open_store(root)
    try:
        ids = list(store.scene_ids())
        if not ids:
            raise ProtocolError(f"Memory root {str(root)!r} holds no scenes.")
        infos = (
            SceneInfo.from_scene(sc)
            for sc in progress_iter(store.iter_scenes(), "protocol build: reading scenes", "scene", total=len(ids),
                                    leave=True)
        )
        content_hash = store.content_hash() if hasattr(store, "content_hash") else None
        meta = dict(getattr(store, "meta", {}) or {})
        protocol = build_protocol_from_scenes(
            infos, seed, memory_root=root, memory_hash=content_hash, memory_meta=meta, **kwargs
        )
    finally:
        close = getattr(store, "close", None)
        if callable(close):
            close()
    return protocol.save(out)


__all__ = [
    "PAPER_SPLIT",
    "RULES",
    "SceneInfo",
    "build_pairs",
    "build_protocol",
    "build_protocol_from_scenes",
    "classify_objects",
    "split_scenes",
    "split_sizes",
    "train_pool_masks",
]

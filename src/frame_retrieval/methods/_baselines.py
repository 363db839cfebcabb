"""Helpers shared by the baseline methods (zero-shot, learned embedding, FRAME-ZS). numpy only.

* :class:`QueryEmbeddings`: memoised query encoding (by encoder name and text), with the encoding time per text;
* :class:`SceneCache`: a per-scene cache of a derived array (normalised or projected object vectors), checked
  against the scene's current array so an edited scene is never served a stale entry;
* :func:`resource`, :func:`object_array`, :func:`check_text_space`: inputs with clear errors;
* :class:`TrainingUnits`, :func:`collect_units`, :func:`sample_epoch`: the learned baselines' training data
  (paper appendix B: all positives, <= 4 near-miss and <= 4 random negatives per unit, one query form per unit
  per epoch).
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from frame_retrieval.memory.model import Scene
from frame_retrieval.methods.base import RankResult, TrainingData, check_is_fitted

logger = logging.getLogger(__name__)

#: Near-miss and random negatives per training unit and epoch (paper appendix B).
MAX_NEAR_MISSES = 4
MAX_RANDOM_NEGATIVES = 4

# encoder name -> text -> (embedding [d] float32, encoding ms of that text). Shared by every method instance of the
# process: the TextEncoder contract says two encoders with the same name give the same vectors.
_MEMO: dict[str, dict[str, tuple[np.ndarray, float]]] = {}


def l2_rows(x: np.ndarray) -> np.ndarray:
    """Row-normalise ``x`` ``[n, d]`` to unit l2 norm (float32); zero rows stay zero."""
    x = np.asarray(x, dtype=np.float32)
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    out: np.ndarray = x / np.maximum(norms, np.float32(1e-12))
    return out


def resource(train: TrainingData, name: str, method: str) -> Any:
    """``train.resources[name]``, or a ValueError saying which method needs it and how to provide it."""
    value = train.resources.get(name) if train.resources else None
    if value is None:
        have = ", ".join(sorted(train.resources)) if train.resources else "none"
        raise ValueError(
            f"Method {method!r} needs the resource {name!r} in TrainingData.resources (it has: {have}). "
            f"The bench harness provides it; when calling fit() yourself pass resources={{{name!r}: ...}}."
        )
    return value


def object_array(scene: Scene, name: str, method: str, dim: int | None = None) -> np.ndarray:
    """The scene's array ``name`` ``[n_objects, d]`` as float32, checking its width against ``dim``."""
    if name not in scene.arrays:
        have = ", ".join(sorted(scene.arrays)) or "none"
        raise ValueError(
            f"Method {method!r} reads the scene array {name!r}, but scene {scene.scene_id!r} has only: {have}. "
            "Skip the method for this memory (base.unmet_needs tells which methods can run)."
        )
    arr = np.asarray(scene.arrays[name], dtype=np.float32)
    if arr.ndim != 2 or arr.shape[0] != scene.n_objects:
        raise ValueError(
            f"Scene {scene.scene_id!r}: array {name!r} has shape {list(arr.shape)}; expected [{scene.n_objects}, d]."
        )
    if dim is not None and arr.shape[1] != dim:
        raise ValueError(
            f"Method {method!r}: scene {scene.scene_id!r} array {name!r} has {arr.shape[1]} columns, but the method "
            f"works with {dim}-d vectors (the encoder's or the training data's dimension). Use memories built with "
            "the same encoders as the training data."
        )
    return arr


def check_text_space(scene: Scene, encoder: Any, method: str) -> None:
    """Fail when the scene's ``"text"`` array was made by another encoder than ``encoder``.

    The encoder is read from ``scene.meta["text_encoder"]`` when the scene records it; the width of the array is
    always checked against ``encoder.dim``.
    """
    recorded = scene.meta.get("text_encoder")
    name = getattr(encoder, "name", None)
    if recorded is not None and name is not None and recorded != name:
        raise ValueError(
            f"Method {method!r}: scene {scene.scene_id!r} has caption embeddings from {recorded!r}, but the query "
            f"encoder is {name!r}; query and caption must share one embedding space. Run with the memory's encoder "
            f"(--text-encoder) or re-embed the captions with {name!r}."
        )
    object_array(scene, "text", method, int(encoder.dim))


class QueryEmbeddings:
    """Memoised query encoding through one text encoder.

    Texts are encoded in batches (:meth:`warm`) and kept by text; the encoding time of a text is the batch time
    divided by the batch size (the amortised cost), and is what :meth:`get` reports, so a cached query still reports
    what encoding it cost rather than a dictionary lookup.
    """

    def __init__(self, encoder: Any) -> None:
        self.encoder = encoder
        key = getattr(encoder, "name", None) or f"{type(encoder).__name__}@{id(encoder)}"
        self._memo = _MEMO.setdefault(str(key), {})

    @property
    def dim(self) -> int:
        return int(self.encoder.dim)

    def warm(self, texts: Sequence[str]) -> None:
        """Encode every text of ``texts`` not memoised yet (in one batch)."""
        todo = sorted({t for t in texts if t not in self._memo})
        if not todo:
            return
        t0 = time.perf_counter()
        vecs = np.asarray(self.encoder.encode(todo), dtype=np.float32)
        per_text = (time.perf_counter() - t0) * 1000.0 / len(todo)
        if vecs.shape != (len(todo), self.dim):
            raise ValueError(
                f"Text encoder {getattr(self.encoder, 'name', self.encoder)!r} returned shape {list(vecs.shape)} for "
                f"{len(todo)} texts; expected [{len(todo)}, {self.dim}]."
            )
        for t, v in zip(todo, vecs, strict=True):
            self._memo[t] = (v, per_text)
        logger.debug("encoded %d query texts with %s (%.2f ms each)", len(todo), self.encoder, per_text)

    def get(self, text: str) -> tuple[np.ndarray, float]:
        """(embedding ``[d]`` float32, encoding ms) of ``text``, encoding it when new."""
        if text not in self._memo:
            self.warm([text])
        return self._memo[text]

    def matrix(self, texts: Sequence[str]) -> np.ndarray:
        """``[len(texts), d]`` float32 embeddings of ``texts`` (encoding the new ones)."""
        self.warm(texts)
        if not texts:
            return np.zeros((0, self.dim), dtype=np.float32)
        return np.stack([self._memo[t][0] for t in texts])


def protocol_query_texts(train: TrainingData) -> list[str]:
    """Every query form text of the protocol (600 for the paper's 60 compositions), plus ``train.query_forms``."""
    texts: list[str] = []
    proto = train.protocol
    if proto is not None:
        for forms in proto.queries.values():
            texts.extend(f.text for f in forms)
    for forms in train.query_forms.values():
        texts.extend(forms)
    return texts


def _digest(arr: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(arr).view(np.uint8).data).hexdigest()


class SceneCache:
    """Per-scene cache of ``fn(scene array)`` (e.g. projected object vectors ``[n_objects, k]``).

    An entry is keyed by scene id and valid while the scene's array is the same object, or has the same content
    (sha1 of its bytes, checked only when the object changed), so editing a scene never serves stale vectors.
    """

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray]) -> None:
        self.fn = fn
        self._entries: dict[str, tuple[np.ndarray, str, np.ndarray]] = {}

    def get(self, scene_id: str, arr: np.ndarray) -> np.ndarray:
        hit = self._entries.get(scene_id)
        if hit is not None and hit[0] is arr:
            return hit[2]
        digest = _digest(arr)
        if hit is not None and hit[1] == digest:
            self._entries[scene_id] = (arr, digest, hit[2])
            return hit[2]
        out = self.fn(arr)
        self._entries[scene_id] = (arr, digest, out)
        return out

    def __len__(self) -> int:
        return len(self._entries)


def finish(object_ids: Sequence[str], scores: np.ndarray, decompose_ms: float, t_score: float) -> RankResult:
    """A :class:`~frame_retrieval.methods.base.RankResult` with ``score_ms`` measured from ``t_score`` (perf_counter)."""
    result = RankResult.from_scores(object_ids, scores, decompose_ms=decompose_ms)
    result.score_ms = (time.perf_counter() - t_score) * 1000.0
    return result


# ---- training units of the learned baselines -------------------------------------------------------------------


@dataclass(frozen=True)
class Unit:
    """One training unit: a seen composition on a train scene (rows index :attr:`TrainingUnits.X`).

    Attributes:
        queries: ``[n_forms]`` int64 rows of :attr:`TrainingUnits.Q` (the composition's frozen query forms).
        positives: ``[n_pos]`` rows of the targets (all used every epoch).
        near_misses: ``[n_nm]`` rows of the near-misses (at most :data:`MAX_NEAR_MISSES` sampled per epoch).
        others: ``[n_other]`` rows of the remaining non-positive pool objects of the scene whose status is known
            (near-misses included, undetermined objects excluded); random negatives are sampled from them.
    """

    scene_id: str
    composition: str
    queries: np.ndarray
    positives: np.ndarray
    near_misses: np.ndarray
    others: np.ndarray


@dataclass
class TrainingUnits:
    """The learned baselines' training data.

    Attributes:
        X: ``[n_pool_objects, d_obj]`` float32 object features of the training-pool objects of the train scenes.
        Q: ``[n_query_texts, d_q]`` float32 query embeddings of the training query forms.
        units: the training units.
    """

    X: np.ndarray
    Q: np.ndarray
    units: list[Unit]


def _pool_features(
    store: Any, scene_ids: Sequence[str], pool: Mapping[str, Sequence[str]], array: str, method: str
) -> tuple[np.ndarray, dict[tuple[str, str], int], dict[str, list[str]]]:
    """(object features of the training pool ``[n_pool, d]``, (scene, object) -> row, scene -> its pool objects).

    A scene the pool does not list contributes all its objects.
    """
    rows: dict[tuple[str, str], int] = {}
    feats: list[np.ndarray] = []
    dim: int | None = None
    X_dim = 0
    pool_rows: dict[str, list[str]] = {}
    for sid in scene_ids:
        scene = store.load(sid)
        arr = object_array(scene, array, method, dim)
        dim = X_dim = int(arr.shape[1])
        members = pool.get(sid, scene.object_ids)
        idx = {oid: i for i, oid in enumerate(scene.object_ids)}
        missing = [o for o in members if o not in idx]
        if missing:
            raise ValueError(
                f"Method {method!r}: the protocol's training pool lists objects {missing[:3]} that scene {sid!r} of "
                "the store does not have; the protocol was built on another memory. Rebuild it."
            )
        start = len(rows)
        for k, oid in enumerate(members):
            rows[(sid, oid)] = start + k
        feats.append(arr[[idx[o] for o in members]])
        pool_rows[sid] = list(members)
    X = np.concatenate(feats, axis=0) if feats else np.zeros((0, X_dim), dtype=np.float32)
    return X, rows, pool_rows


def collect_units(
    train: TrainingData, array: str, queries: QueryEmbeddings, method: str, normalize: bool = True
) -> TrainingUnits:
    """Build the training units from ``train.protocol.pairs("train")`` and ``train.store``.

    Args:
        train: needs ``protocol`` (a :class:`~frame_retrieval.protocol.Protocol`) and ``store`` (``.load(scene_id)``).
        array: the object-side scene array (``"visual"`` or ``"text"``).
        queries: the query encoder (its memo is filled with every training query form).
        normalize: l2-normalise the object features.
    """
    proto, store = train.protocol, train.store
    if proto is None or store is None:
        raise ValueError(
            f"Method {method!r} trains on the protocol's training units: TrainingData needs protocol= (a loaded "
            "Protocol) and store= (the MemoryStore it was built on); got "
            f"protocol={type(proto).__name__}, store={type(store).__name__}."
        )
    pairs = list(proto.pairs("train"))
    if not pairs:
        raise ValueError(
            f"Method {method!r}: the protocol has no training units (no kept train pairs); nothing to fit."
        )
    scene_ids = sorted({p.scene_id for p in pairs})
    X, rows, pool_rows = _pool_features(store, scene_ids, proto.train_pool, array, method)
    if normalize:
        X = l2_rows(X)
    qtexts: list[str] = []
    qrow: dict[str, int] = {}
    units: list[Unit] = []
    for p in pairs:
        for qid in p.query_ids:
            if qid not in qrow:
                qrow[qid] = len(qtexts)
                qtexts.append(proto.query(qid).text)
        if not p.query_ids:
            continue
        pos = {rows[(p.scene_id, o)] for o in p.targets}
        unknown = {rows[(p.scene_id, o)] for o in p.unknown if (p.scene_id, o) in rows}
        near = [rows[(p.scene_id, o)] for o in p.near_misses]
        others = [rows[(p.scene_id, o)] for o in pool_rows[p.scene_id]]
        others = [r for r in others if r not in pos and r not in unknown]
        units.append(
            Unit(
                scene_id=p.scene_id,
                composition=p.composition,
                queries=np.array([qrow[q] for q in p.query_ids], dtype=np.int64),
                positives=np.array(sorted(pos), dtype=np.int64),
                near_misses=np.array(near, dtype=np.int64),
                others=np.array(others, dtype=np.int64),
            )
        )
    Q = queries.matrix(qtexts)
    logger.info(
        "%s: %d training units over %d scenes, %d pool objects, %d query forms",
        method,
        len(units),
        len(scene_ids),
        X.shape[0],
        len(qtexts),
    )
    return TrainingUnits(X=X, Q=Q, units=units)


def sample_epoch(
    units: Sequence[Unit],
    rng: np.random.Generator,
    max_near: int = MAX_NEAR_MISSES,
    max_random: int = MAX_RANDOM_NEGATIVES,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One epoch of training samples, in unit order (shuffle them before batching).

    Per unit: one query form drawn uniformly; every positive (label 1); up to ``max_near`` near-misses drawn
    without replacement (label 0); up to ``max_random`` random negatives drawn without replacement from the unit's
    other non-positive objects, excluding the near-misses drawn this epoch (label 0).

    Returns:
        ``(q, o, y)``: ``[n_samples]`` int64 query rows, ``[n_samples]`` int64 object rows, ``[n_samples]`` float32
        labels.
    """
    qs: list[np.ndarray] = []
    os_: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for u in units:
        q = int(u.queries[rng.integers(len(u.queries))])
        near = u.near_misses
        if len(near) > max_near:
            near = rng.choice(near, size=max_near, replace=False)
        pool = np.setdiff1d(u.others, near, assume_unique=False)
        rand = rng.choice(pool, size=max_random, replace=False) if len(pool) > max_random else pool
        objs = np.concatenate([u.positives, near, rand]).astype(np.int64)
        qs.append(np.full(len(objs), q, dtype=np.int64))
        os_.append(objs)
        ys.append(np.concatenate([np.ones(len(u.positives)), np.zeros(len(near) + len(rand))]).astype(np.float32))
    if not qs:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0, dtype=np.float32)
    return np.concatenate(qs), np.concatenate(os_), np.concatenate(ys)


def mlp_forward(x: np.ndarray, layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Inference of an exported MLP in numpy: ``x @ W + b`` per layer, ReLU between layers (dropout is off).

    Args:
        x: ``[n, d_in]`` float32.
        layers: ``(W [d_in, d_out], b [d_out])`` per linear layer.

    Returns:
        ``[n, d_out_last]`` float32.
    """
    h = np.asarray(x, dtype=np.float32)
    for i, (w, b) in enumerate(layers):
        h = h @ w + b
        if i < len(layers) - 1:
            np.maximum(h, 0.0, out=h)
    return h


__all__ = [
    "MAX_NEAR_MISSES",
    "MAX_RANDOM_NEGATIVES",
    "QueryEmbeddings",
    "SceneCache",
    "TrainingUnits",
    "Unit",
    "check_text_space",
    "collect_units",
    "finish",
    "l2_rows",
    "mlp_forward",
    "object_array",
    "protocol_query_texts",
    "resource",
    "sample_epoch",
]


class CosineZeroShot:
    """Base of the zero-shot cosine methods: score(o, q) = cos(E(q), l2norm(A(o))) for one scene array A.

    Subclasses set ``name``, ``needs``, ``array`` (the scene array) and ``encoder_resource`` (the
    ``TrainingData.resources`` key of the encoder E that maps queries into that array's space).
    """

    name = "cosine-zero-shot"
    needs: frozenset[str] = frozenset()
    array = "visual"
    encoder_resource = "visual_text_encoder"

    def fit(self, train: TrainingData) -> Any:
        """Record the encoder and encode the protocol's query forms once (no training)."""
        self.queries_ = QueryEmbeddings(resource(train, self.encoder_resource, self.name))
        self.queries_.warm(protocol_query_texts(train))
        self._objects = SceneCache(l2_rows)
        return self

    def check_scene(self, scene: Scene) -> np.ndarray:
        """The scene's array ``[n_objects, d]`` after checking it lives in the encoder's space."""
        return object_array(scene, self.array, self.name, self.queries_.dim)

    def encode(self, query: str) -> tuple[np.ndarray, float]:
        """(query embedding ``[d]``, encoding ms incl. the lookup)."""
        check_is_fitted(self, "queries_")
        t0 = time.perf_counter()
        q, enc_ms = self.queries_.get(query)
        return q, enc_ms + (time.perf_counter() - t0) * 1000.0

    def score(self, scene: Scene, q: np.ndarray) -> np.ndarray:
        """``[n_objects]`` cosines between ``q`` and the scene's normalised array rows (rows cached per scene)."""
        A = self._objects.get(scene.scene_id, self.check_scene(scene))
        out: np.ndarray = A @ q
        return out

    def rank(self, scene: Scene, query: str, composition: str) -> RankResult:
        q, decompose_ms = self.encode(query)
        t1 = time.perf_counter()
        return finish(scene.object_ids, self.score(scene, q), decompose_ms, t1)

"""Cross-scene search: one query ranked over the objects of every scene of a memory (numpy only on the query path).

The score of an object is the FRAME rule of :func:`frame_retrieval.retrieval.score_objects` on its scene's score
cache, so an object scores exactly as in a one-scene answer; the ranking is over all objects together: score
descending, ties by scene order (the memory's, or the order of ``scene_ids``) then by row. The merged per-scene
top-k answers give the same list (``tests/test_search.py``).

Where the scores come from: on a database memory (SQLite or PostgreSQL) the stored score caches alone are read, in
one snapshot (:meth:`frame_retrieval.memory.db.DbStore.read_scores`: no objects, no embeddings); a scene whose cache
is missing or outdated for the probes is loaded and scored in RAM (not written back; ``frame probes cache``
ingests). On a memory folder every scene is loaded (the file format has no cheaper read). SQLite and folders rank
in-process; on PostgreSQL a top-k search is **ranked inside the server** (:func:`search_in_sql`: the score rows are
also stored as ``real[]``, and the weighted sum is computed in float8 with the same operations as the in-process
rule, so the same scores and order), and only the k best rows travel (``scripts/bench_scale.py`` measures both).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frame_retrieval.retrieval import (
    DecompositionLike,
    nothing_to_rank_note,
    rank,
    score_objects,
    usable_terms,
)


@dataclass(frozen=True)
class SearchHit:
    """One object found by a cross-scene search: its scene, id, row in the scene, score and evidence."""

    scene_id: str
    object_id: str
    row: int
    score: float
    evidence: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        return {"scene_id": self.scene_id, "object_id": self.object_id, "row": self.row, "score": self.score,
                "evidence": dict(self.evidence)}


@dataclass(frozen=True)
class SearchAnswer:
    """The ranked answer of a cross-scene search.

    Attributes:
        hits: the best objects over all scenes searched, best first (at most top-k).
        weights, exclusions, dropped, note: as in :class:`frame_retrieval.retrieval.Answer`.
        n_scenes, n_objects: how many scenes and objects were searched.
        computed: the scenes whose score cache was missing or outdated for the probes (scored in RAM).
    """

    hits: list[SearchHit]
    weights: dict[str, float] = field(default_factory=dict)
    exclusions: dict[str, float] = field(default_factory=dict)
    dropped: list[str] = field(default_factory=list)
    note: str = ""
    n_scenes: int = 0
    n_objects: int = 0
    computed: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "weights": dict(self.weights), "exclusions": dict(self.exclusions), "dropped": list(self.dropped),
            "note": self.note, "n_scenes": self.n_scenes, "n_objects": self.n_objects,
            "computed": list(self.computed), "hits": [h.to_json() for h in self.hits],
        }


def search_scores(
    parts: Sequence[tuple[str, Sequence[str], np.ndarray]],
    columns: Sequence[str],
    decomposition: DecompositionLike,
    top_k: int | None = 5,
) -> SearchAnswer:
    """Rank the objects of several scenes together.

    Args:
        parts: per scene ``(scene_id, object ids, S)``, ``S`` the ``[n_objects, len(columns)]`` probe scores.
        columns: the attribute of each column of every ``S``.
        decomposition: weights (and exclusions); attributes without a column are dropped (reported).
        top_k: how many hits (None: all).
    """
    if top_k is not None and top_k < 1:
        raise ValueError(f"top_k must be a positive integer or None; got {top_k!r}.")
    weights, exclusions, dropped = usable_terms(columns, decomposition)
    notes = [f"no probe for {', '.join(dropped)} (dropped)"] if dropped else []
    n_objects = sum(len(ids) for _, ids, _ in parts)
    if not weights and not exclusions:
        notes.append(nothing_to_rank_note(decomposition))
        return SearchAnswer(hits=[], dropped=dropped, note="; ".join(notes), n_scenes=len(parts), n_objects=n_objects)
    per_scene = [score_objects(S, columns, decomposition) for _, _, S in parts]
    scores = np.concatenate(per_scene) if per_scene else np.zeros(0)
    starts = np.cumsum([0] + [s.shape[0] for s in per_scene])
    order = rank(scores, top_k)  # ties by global index = (scene order, row)
    col = {a: j for j, a in enumerate(columns)}
    used = list(weights) + [a for a in exclusions if a not in weights]
    used_idx = [col[a] for a in used]
    hits = []
    for g in order:
        p = int(np.searchsorted(starts, g, side="right")) - 1
        sid, ids, S = parts[p]
        row = int(g - starts[p])
        hits.append(SearchHit(scene_id=sid, object_id=ids[row], row=row, score=float(scores[g]),
                              evidence={a: float(S[row, j]) for a, j in zip(used, used_idx, strict=True)}))
    return SearchAnswer(hits=hits, weights=weights, exclusions=exclusions, dropped=dropped, note="; ".join(notes),
                        n_scenes=len(parts), n_objects=n_objects)


def memory_scores(
    store: Any, probes: Any, scene_ids: Sequence[str] | None = None
) -> tuple[list[tuple[str, list[str], np.ndarray]], list[str]]:
    """Every scene's score matrix for ``probes`` (``[n_objects, n_attributes]`` float32) and object ids, and the
    scenes whose stored cache was missing or outdated (scored in RAM, not written back).

    Args:
        store: a :class:`~frame_retrieval.memory.db.DbStore` (reads only the caches) or a memory folder's
            :class:`~frame_retrieval.memory.store.MemoryStore` (loads every scene).
        scene_ids: the scenes to read, in this order (default: all, in the memory's order).
    Raises:
        KeyError: a scene of ``scene_ids`` is not in the memory.
    """
    from frame_retrieval.memory.db import DbStore
    from frame_retrieval.probes.cache import cache_name, cache_status, ensure_cache, stored_cache_status

    name = cache_name(probes)
    parts: list[tuple[str, list[str], np.ndarray]] = []
    computed: list[str] = []
    if isinstance(store, DbStore):
        for sid, ids, info, S in store.read_scores(name, scene_ids):
            if S is not None and stored_cache_status(info, S.shape, ids, probes) == "valid":
                parts.append((sid, ids, S))
                continue
            scene = store.load(sid)
            parts.append((sid, scene.object_ids, ensure_cache(scene, probes)))
            computed.append(sid)
        return parts, computed
    wanted = list(scene_ids) if scene_ids is not None else store.scene_ids()
    for sid in wanted:
        scene = store.load(sid)  # KeyError with close ids for an unknown scene
        if cache_status(scene, probes) != "valid":
            computed.append(sid)
        parts.append((sid, scene.object_ids, ensure_cache(scene, probes)))
    return parts, computed


def search_in_sql(
    store: Any, probes: Any, decomposition: DecompositionLike, top_k: int, scene_ids: Sequence[str] | None = None
) -> SearchAnswer:
    """:func:`search_scores` over a PostgreSQL memory, ranked inside the server: the top k of every scene whose
    stored cache is valid for ``probes`` come from one SQL query (:meth:`DbStore.rank_sql`, the same float8
    operations as the in-process rule, so the same scores and order); a scene whose cache is missing or outdated is
    loaded and scored in RAM (reported in ``computed``); the two lists are merged by score, scene order, row."""
    from frame_retrieval.probes.cache import cache_info_matches, cache_name, ensure_cache
    from frame_retrieval.retrieval import _exact_scores, _terms

    if top_k < 1:
        raise ValueError(f"top_k must be a positive integer or None; got {top_k!r}.")
    columns = list(probes.attributes)
    name = cache_name(probes)
    states = store.cache_states(name, scene_ids)
    n_objects = sum(n for _, n, *_ in states)
    weights, exclusions, dropped = usable_terms(columns, decomposition)
    notes = [f"no probe for {', '.join(dropped)} (dropped)"] if dropped else []
    if not weights and not exclusions:
        notes.append(nothing_to_rank_note(decomposition))
        return SearchAnswer(hits=[], dropped=dropped, note="; ".join(notes), n_scenes=len(states), n_objects=n_objects)
    idx, coefs, ones = _terms(columns, weights, exclusions)
    term_attrs = [*weights, *exclusions]
    valid = [sid for sid, _, info, n_cols, rows_ok in states
             if rows_ok and n_cols == probes.n_attributes and cache_info_matches(info, probes)]
    pos = {sid: i for i, (sid, *_) in enumerate(states)}
    found: list[tuple[float, int, int, SearchHit]] = []
    for sid, row, oid, score, vals in store.rank_sql(name, valid, idx, coefs, ones, top_k):
        found.append((-score, pos[sid], row, SearchHit(sid, oid, row, score, dict(zip(term_attrs, vals, strict=True)))))
    valid_set = set(valid)
    computed = [sid for sid, *_ in states if sid not in valid_set]
    for sid in computed:
        scene = store.load(sid)
        S = ensure_cache(scene, probes)
        scores = _exact_scores(S, idx, coefs, ones)
        for row in rank(scores, top_k):
            r = int(row)
            found.append((-float(scores[r]), pos[sid], r, SearchHit(
                sid, scene.object_ids[r], r, float(scores[r]),
                {a: float(S[r, j]) for a, j in zip(term_attrs, idx, strict=True)})))
    found.sort(key=lambda t: t[:3])
    return SearchAnswer(hits=[h for *_, h in found[:top_k]], weights=weights, exclusions=exclusions, dropped=dropped,
                        note="; ".join(notes), n_scenes=len(states), n_objects=n_objects, computed=computed)


def search_memory(
    memory: Any,
    probes_dir: Any,
    text: str,
    top_k: int | None = 5,
    scene_ids: Sequence[str] | None = None,
    backend: str = "lexicon",
    decomposer_config: Mapping[str, Any] | None = None,
) -> tuple[SearchAnswer, dict[str, Any]]:
    """Decompose ``text`` and rank the objects of every scene of ``memory`` (the `frame search` command).

    ``memory``: a memory folder, an SQLite file or a ``postgresql://`` URL. ``scene_ids``: only these scenes (ties
    then follow their order). Returns (answer, decomposition JSON).
    """
    from dataclasses import replace

    from frame_retrieval.memory.db import open_reader
    from frame_retrieval.probes.model import ProbeSet
    from frame_retrieval.queries.factory import get_decomposer
    from frame_retrieval.retrieval import carried_note

    decomposer = get_decomposer(backend, **dict(decomposer_config or {}))  # a bad backend/endpoint fails first
    probes = ProbeSet.load(probes_dir)
    if scene_ids is not None:
        scene_ids = list(dict.fromkeys(scene_ids))
        if not scene_ids:
            raise ValueError("No scene to search: --scenes names none. Give scene ids separated by commas, or leave "
                             "--scenes out to search every scene.")
    decomposition = decomposer.decompose(text)
    with open_reader(memory) as store:
        if top_k is not None and getattr(store, "engine", None) == "postgresql":
            answer = search_in_sql(store, probes, decomposition, top_k, scene_ids)
        else:
            parts, computed = memory_scores(store, probes, scene_ids)
            answer = replace(search_scores(parts, probes.attributes, decomposition, top_k=top_k), computed=computed)
    # the decomposer's note (e.g. the object asked for is not in the vocabulary), as a one-scene answer carries it
    answer = replace(answer, note=carried_note(answer.note, bool(answer.hits), decomposition))
    to_json = getattr(decomposition, "to_json", None)
    dec = (
        to_json()
        if callable(to_json)
        else {"weights": dict(decomposition.weights), "exclusions": dict(decomposition.exclusions)}
    )
    return answer, dec


__all__ = ["SearchAnswer", "SearchHit", "memory_scores", "search_in_sql", "search_memory", "search_scores"]

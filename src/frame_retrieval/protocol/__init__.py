"""The retrieval protocol (paper section 3): scene split, asset-disjoint training pool, seen/unseen compositions,
answerable composition-scene combinations with targets and near-misses, and 10 frozen query forms per composition.

Build it with :func:`build_protocol` (from a memory root) or :func:`build_protocol_from_scenes` (store-agnostic),
read it back with :meth:`Protocol.load`, and compare it with the paper with :func:`protocol_stats`.
Small real sets use the k-fold protocol (:func:`build_kfold_protocol`, :class:`KFoldProtocol`): one ordinary
fixed-split protocol per fold of houses.
"""

from __future__ import annotations

from frame_retrieval.protocol.build import (
    SceneInfo,
    build_protocol,
    build_protocol_from_scenes,
    classify_objects,
    split_scenes,
    split_sizes,
)
from frame_retrieval.protocol.kfold import (
    KFoldProtocol,
    build_kfold_protocol,
    build_kfold_protocol_from_scenes,
    is_kfold_protocol,
)
from frame_retrieval.protocol.model import PROTOCOL_VERSION, SPLITS, Pair, Protocol, ProtocolError
from frame_retrieval.protocol.paraphrase import (
    QueryForm,
    check_query_form,
    generate_all_query_forms,
    generate_query_forms,
    head_noun,
)
from frame_retrieval.protocol.stats import protocol_stats, render_stats_text

__all__ = [
    "PROTOCOL_VERSION",
    "SPLITS",
    "KFoldProtocol",
    "Pair",
    "Protocol",
    "ProtocolError",
    "QueryForm",
    "SceneInfo",
    "build_kfold_protocol",
    "build_kfold_protocol_from_scenes",
    "build_protocol",
    "build_protocol_from_scenes",
    "check_query_form",
    "classify_objects",
    "generate_all_query_forms",
    "generate_query_forms",
    "head_noun",
    "is_kfold_protocol",
    "protocol_stats",
    "render_stats_text",
    "split_scenes",
    "split_sizes",
]

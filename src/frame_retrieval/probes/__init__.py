"""Attribute probes: training (torch, lazily imported), numpy inference, validation report, score cache.

Importing this package pulls in numpy only; :func:`train_probes` imports torch when called.
"""

from __future__ import annotations

from typing import Any

from frame_retrieval.probes.cache import (
    add_objects,
    cache_name,
    cache_status,
    cached_scores,
    compute_cache,
    drop_caches,
    ensure_cache,
    lazy_scores,
    remove_objects,
)
from frame_retrieval.probes.config import ProbeConfig
from frame_retrieval.probes.inputs import INPUT_KINDS, build_inputs, l2norm
from frame_retrieval.probes.model import ProbeSet
from frame_retrieval.probes.report import average_precision, format_report, probe_report


def train_probes(*args: Any, **kwargs: Any) -> ProbeSet:
    """See :func:`frame_retrieval.probes.train.train_probes` (imports torch)."""
    from frame_retrieval.probes.train import train_probes as _train

    return _train(*args, **kwargs)


def train_probe_single(*args: Any, **kwargs: Any) -> ProbeSet:
    """See :func:`frame_retrieval.probes.train.train_probe_single` (imports torch)."""
    from frame_retrieval.probes.train import train_probe_single as _train

    return _train(*args, **kwargs)


__all__ = [
    "INPUT_KINDS",
    "ProbeConfig",
    "ProbeSet",
    "add_objects",
    "average_precision",
    "build_inputs",
    "cache_name",
    "cache_status",
    "cached_scores",
    "compute_cache",
    "drop_caches",
    "ensure_cache",
    "format_report",
    "l2norm",
    "lazy_scores",
    "probe_report",
    "remove_objects",
    "train_probe_single",
    "train_probes",
]

"""The report's figures (matplotlib, Agg backend, PNG): per-scene P@1 box plot and per-class P@1 bar chart.

matplotlib is imported inside the functions (it is in the ``bench`` extra, not on the query path).
"""

from __future__ import annotations

import io
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from frame_retrieval._io import atomic_write_bytes

logger = logging.getLogger(__name__)

CLASSES: tuple[str, ...] = ("C1", "C2", "C3", "C4", "C5", "C6")


def _pyplot() -> Any:
    from frame_retrieval._deps import require

    matplotlib = require("matplotlib", "bench", "the report's plots")
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
    logger.info("wrote %s", path)
    return path


def per_scene_boxplot(
    per_scene: Mapping[str, Sequence[float]],
    path: str | Path,
    labels: Mapping[str, str] | None = None,
    title: str = "Per-scene test P@1 (%)",
) -> Path:
    """Box plot of per-scene P@1, one box per method (the paper's per-scene figure).

    Boxes span Q1-Q3 with the median as a line, whiskers reach the minimum and maximum (no outliers drawn),
    and a white dot marks the mean.

    Args:
        per_scene: method -> per-scene P@1 values in percent, ``[n_scenes]`` (methods in display order).
        path: the PNG to write (atomically).
        labels: method -> display name.
    """
    plt = _pyplot()
    names = [m for m, v in per_scene.items() if len(v) > 0]
    if not names:
        raise ValueError("per_scene_boxplot needs at least one method with per-scene values; got none.")
    data = [list(per_scene[m]) for m in names]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.0 + 0.9 * len(names)), 4.0))
    ax.boxplot(
        data,
        whis=(0, 100),
        showmeans=True,
        showfliers=False,
        meanprops={"marker": "o", "markerfacecolor": "white", "markeredgecolor": "black", "markersize": 6},
        medianprops={"color": "black"},
    )
    ax.set_xticks(range(1, len(names) + 1))
    ax.set_xticklabels([(labels or {}).get(m, m) for m in names], rotation=30, ha="right")
    ax.set_ylabel("P@1 (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)


def per_class_bars(
    per_class: Mapping[str, Mapping[str, float]],
    path: str | Path,
    labels: Mapping[str, str] | None = None,
    paper: Mapping[str, Mapping[str, float]] | None = None,
    title: str = "Per-class test P@1 (%)",
) -> Path:
    """Grouped bars of P@1 per composition class (C1-C6), one bar per method; the paper's figure as a black tick.

    Args:
        per_class: method -> {"C1": .., ..., "C6": ..} in percent (classes absent for a method are left out).
        path: the PNG to write (atomically).
        labels: method -> display name.
        paper: method -> the paper's per-class P@1, drawn as a short black line over the method's bar.
    """
    plt = _pyplot()
    names = list(per_class)
    if not names:
        raise ValueError("per_class_bars needs at least one method; got none.")
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(CLASSES) + 0.25 * len(names)), 4.0))
    for j, m in enumerate(names):
        xs, ys, px, py = [], [], [], []
        for i, c in enumerate(CLASSES):
            x = i - 0.4 + width * (j + 0.5)
            if c in per_class[m]:
                xs.append(x)
                ys.append(float(per_class[m][c]))
            ref = (paper or {}).get(m, {})
            if c in ref:
                px.append(x)
                py.append(float(ref[c]))
        ax.bar(xs, ys, width=width * 0.95, label=(labels or {}).get(m, m))
        if px:
            ax.scatter(px, py, marker="_", s=120, color="black", zorder=3)
    if paper and any(m in paper for m in names):
        ax.scatter([], [], marker="_", s=120, color="black", label="paper")
    ax.set_xticks(range(len(CLASSES)))
    ax.set_xticklabels(CLASSES)
    ax.set_ylabel("P@1 (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)


__all__ = ["CLASSES", "per_class_bars", "per_scene_boxplot"]

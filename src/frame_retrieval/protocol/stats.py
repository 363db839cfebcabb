"""Protocol statistics beside the paper's tables 1 and 2.

Table 1 (per class C1-C6 and Total): validation and test query-scene pairs, and targets / near-misses per scene
averaged over the answerable composition-scene combinations of *both* val and test (as the paper does).
Table 2 (per split): scenes, objects per scene, rooms per scene.

Every figure comes with the paper's figure (:data:`frame_retrieval.vocab.PAPER_TABLE1` / ``PAPER_TABLE2``) and the
ratio ours / paper; figures outside a factor of 2 are listed under ``outside_2x``.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from frame_retrieval.protocol.model import SPLITS, Protocol
from frame_retrieval.vocab import CLASS_NAMES, PAPER_TABLE1, PAPER_TABLE2

logger = logging.getLogger(__name__)

TABLE1_COLUMNS: tuple[str, ...] = ("val_pairs", "test_pairs", "targets_per_scene", "near_misses_per_scene")
TABLE2_COLUMNS: tuple[str, ...] = ("train", "val", "test")


def _ratio(ours: float | None, paper: float | None) -> float | None:
    if ours is None or paper is None or paper == 0:
        return None
    return round(float(ours) / float(paper), 4)


def _mean(xs: list[int]) -> float | None:
    return round(float(np.mean(xs)), 4) if xs else None


def _table1(protocol: Protocol) -> dict[str, dict[str, dict[str, float | None]]]:
    """Table 1 per class and in total: validation and test pairs, targets and near-misses per scene, with the
    paper's figure and the ratio."""
    evalpairs = [p for p in protocol.all_pairs if p.split in ("val", "test")]
    table1: dict[str, dict[str, dict[str, float | None]]] = {}
    for cls in (*CLASS_NAMES, "Total"):
        sel = evalpairs if cls == "Total" else [p for p in evalpairs if p.cls == cls]
        nm_sel = [p for p in sel if p.cls != "C1"]
        ours: dict[str, float | None] = {
            "val_pairs": sum(p.n_pairs for p in sel if p.split == "val"),
            "test_pairs": sum(p.n_pairs for p in sel if p.split == "test"),
            "targets_per_scene": _mean([len(p.targets) for p in sel]),
            "near_misses_per_scene": None if cls == "C1" else _mean([len(p.near_misses) for p in nm_sel]),
        }
        paper = PAPER_TABLE1[cls]
        table1[cls] = {
            col: {"ours": ours[col], "paper": paper.get(col), "ratio": _ratio(ours[col], paper.get(col))}
            for col in TABLE1_COLUMNS
        }
    return table1


def _table2(protocol: Protocol) -> dict[str, dict[str, dict[str, float | None]]]:
    """Table 2 per split: scenes, objects and rooms per scene, with the paper's figure and the ratio."""
    scenes = protocol.meta.get("scenes", {})
    splits = protocol.splits
    ours2: dict[str, dict[str, float | None]] = {
        "Scenes": {sp: len(splits[sp]) for sp in SPLITS},
        "Objects / scene": {sp: _mean([scenes[s]["n_objects"] for s in splits[sp] if s in scenes]) for sp in SPLITS},
        "Rooms / scene": {sp: _mean([scenes[s]["n_rooms"] for s in splits[sp] if s in scenes]) for sp in SPLITS},
    }
    table2 = {
        row: {
            col: {
                "ours": ours2[row][col],
                "paper": PAPER_TABLE2[row][col],
                "ratio": _ratio(ours2[row][col], PAPER_TABLE2[row][col]),
            }
            for col in TABLE2_COLUMNS
        }
        for row in PAPER_TABLE2
    }
    return table2


def protocol_stats(protocol: Protocol, store: Any | None = None) -> dict[str, Any]:
    """The analogues of the paper's tables 1 and 2, each figure beside the paper's.

    Args:
        protocol: a built or loaded protocol.
        store: optional scene memory store; when given, its content hash is compared with the protocol's
            (``memory_matches``) so a report can flag a protocol built from other memories.

    Returns:
        ``{"label", "synthetic", "protocol", "memory_root", "seed", "hash", "rows", "table1", "table2",
        "train_pool", "outside_2x", "memory_matches"}``; ``rows`` is a flat list of
        ``{"table": "1"|"2", "row", "column", "ours", "paper", "ratio"}``.
    """
    table1, table2 = _table1(protocol), _table2(protocol)
    rows: list[dict[str, Any]] = []
    for table, data in (("1", table1), ("2", table2)):
        for row, cols in data.items():
            for col, cell in cols.items():
                rows.append({"table": table, "row": row, "column": col, **cell})
    outside = [
        f"table {r['table']} {r['row']} {r['column']}: {r['ours']} vs {r['paper']}"
        for r in rows
        if r["paper"] is not None and (r["ratio"] is None or not 0.5 <= r["ratio"] <= 2.0)
    ]
    matches: bool | None = None
    if store is not None and hasattr(store, "content_hash") and protocol.memory_hash:
        matches = store.content_hash() == protocol.memory_hash
        if not matches:
            logger.warning("the memory store's content hash differs from the one the protocol was built from")
    counts = protocol.meta.get("counts", {})
    return {
        "label": "synthetic world" if protocol.synthetic else "real data",
        "synthetic": protocol.synthetic,
        "protocol": str(protocol.root) if protocol.root else None,
        "memory_root": str(protocol.memory_root) if protocol.memory_root else None,
        "seed": protocol.seed,
        "hash": protocol.meta.get("hash"),
        "rows": rows,
        "table1": table1,
        "table2": table2,
        "train_pool": {
            "objects": counts.get("train_pool_objects"),
            "removed_objects": counts.get("train_pool_removed_objects"),
            "removed_share": counts.get("train_pool_removed_share"),
            "removed_assets": counts.get("train_pool_removed_assets"),
            "train_units": counts.get("combinations", {}).get("train"),
        },
        "outside_2x": outside,
        "memory_matches": matches,
    }


def _fmt(x: float | None, digits: int) -> str:
    if x is None:
        return "-"
    if digits == 0:
        return f"{round(x):,}"
    return f"{x:,.{digits}f}"


def _cell(cell: dict[str, float | None], digits: int) -> str:
    ours, paper = _fmt(cell["ours"], digits), _fmt(cell["paper"], digits)
    ratio = f"x{cell['ratio']:.2f}" if cell["ratio"] is not None else ""
    return f"{ours} / {paper} {ratio}".rstrip()


def render_stats_text(stats: dict[str, Any]) -> str:
    """A readable side-by-side rendering of :func:`protocol_stats` (ours / paper xratio)."""
    label = stats["label"]
    lines = [f"Protocol statistics ({label}; each cell: ours / paper xratio)", ""]
    lines.append(f"Table 1: query-scene pairs and difficulty per class ({label})")
    header = f"{'Class':<34}{'Val. pairs':>24}{'Test pairs':>24}{'Targets/scene':>24}{'Near-miss/scene':>24}"
    lines += [header, "-" * len(header)]
    for cls, cols in stats["table1"].items():
        name = f"{cls}: {CLASS_NAMES[cls]}" if cls in CLASS_NAMES else cls
        cells = [_cell(cols[c], 0 if c.endswith("pairs") else 2) for c in TABLE1_COLUMNS]
        lines.append(f"{name:<34}" + "".join(f"{c:>24}" for c in cells))
    lines += ["", f"Table 2: scene-level statistics per split ({label})"]
    header2 = f"{'':<22}{'Train':>24}{'Val':>24}{'Test':>24}"
    lines += [header2, "-" * len(header2)]
    for row, cols in stats["table2"].items():
        digits = 0 if row == "Scenes" else 2
        lines.append(f"{row:<22}" + "".join(f"{_cell(cols[c], digits):>24}" for c in TABLE2_COLUMNS))
    tp = stats["train_pool"]
    lines += [
        "",
        f"Asset-disjoint training pool: {tp['objects']} objects; removed {tp['removed_objects']} train objects "
        f"({100 * (tp['removed_share'] or 0):.1f}%, {tp['removed_assets']} assets); {tp['train_units']} training units.",
    ]
    if stats["outside_2x"]:
        lines.append("Outside a factor of 2 of the paper: " + "; ".join(stats["outside_2x"]))
    else:
        lines.append("Every figure is within a factor of 2 of the paper's.")
    if stats.get("memory_matches") is False:
        lines.append("WARNING: the memory store changed since this protocol was built.")
    return "\n".join(lines)


__all__ = ["TABLE1_COLUMNS", "TABLE2_COLUMNS", "protocol_stats", "render_stats_text"]

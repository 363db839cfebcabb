"""Probe validation report: per-attribute and per-family average precision beside the paper's figures."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from frame_retrieval.probes.model import ProbeSet
from frame_retrieval.vocab import (
    ATTRIBUTE_INDEX,
    FAMILIES,
    FAMILY_GROUPS,
    FAMILY_OF,
    N_ATTRIBUTES,
    PAPER_PROBE_AP,
    PAPER_PROBE_FAMILY_AP,
    family_group_of,
)


def average_precision(y_true: np.ndarray, scores: np.ndarray) -> float:
    """Average precision of ``scores`` ``[n]`` for binary ``y_true`` ``[n]`` (1 positive, 0 negative).

    AP = sum_k (R_k - R_{k-1}) P_k over the distinct score thresholds in decreasing order; tied scores form one
    threshold (same definition as scikit-learn's ``average_precision_score``). NaN when there is no positive.
    """
    y = np.asarray(y_true).astype(bool).ravel()
    s = np.asarray(scores, dtype=np.float64).ravel()
    if y.shape != s.shape:
        raise ValueError(f"y_true and scores must have the same length; got {y.shape} and {s.shape}.")
    n_pos = int(y.sum())
    if n_pos == 0:
        return float("nan")
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    last = np.r_[np.nonzero(np.diff(s))[0], s.size - 1]  # last index of each tie group
    tp = np.cumsum(y)[last].astype(np.float64)
    fp = (last + 1) - tp
    precision = tp / (tp + fp)
    recall = tp / n_pos
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


def _mean(values: list[float]) -> float | None:
    vals = [v for v in values if v is not None and not math.isnan(v)]
    return float(np.mean(vals)) if vals else None


def _paper_column(input_kind: str) -> int | None:
    return {"vis": 0, "vt": 1}.get(input_kind)


def probe_report(probes: ProbeSet, X_val: np.ndarray, Y_val: np.ndarray) -> dict[str, Any]:
    """Validation AP per attribute, per family and per paper group.

    Args:
        probes: trained probes.
        X_val: ``[n_val, d]`` validation inputs (the protocol's validation scenes).
        Y_val: ``[n_val, 47]`` int8 labels (1/0/-1; unknown labels are left out of that attribute's AP).

    Returns:
        ``{"input_kind", "n_val_objects", "attributes": {attr: {"family", "group", "ap", "n_pos_val", "n_neg_val",
        "n_pos_train", "paper_ap", "paper_n_pos_val"}}, "families": {family: {"ap", "n_attributes", "paper_ap"}},
        "groups": {group: {"ap", "n_attributes", "paper_ap"}}, "skipped": {attr: reason}}``.
        Family and group AP are means over their attributes' AP (as in the paper). Paper figures are given for
        ``vis`` and ``vt`` inputs only (None otherwise).
    """
    Y_val = np.asarray(Y_val)
    if Y_val.ndim != 2 or Y_val.shape[1] != N_ATTRIBUTES or Y_val.shape[0] != np.asarray(X_val).shape[0]:
        raise ValueError(f"Y_val must be [n_val, {N_ATTRIBUTES}] matching X_val; got {Y_val.shape}.")
    S = probes.predict(X_val)
    col = _paper_column(probes.input_kind)
    attrs: dict[str, Any] = {}
    for j, a in enumerate(probes.attributes):
        y = Y_val[:, ATTRIBUTE_INDEX[a]]
        known = y != -1
        ap = average_precision(y[known] == 1, S[known, j]) if known.any() else float("nan")
        paper = PAPER_PROBE_AP.get(a)
        attrs[a] = {
            "family": FAMILY_OF[a],
            "group": family_group_of(a),
            "ap": None if math.isnan(ap) else round(ap, 6),
            "n_pos_val": int((y == 1).sum()),
            "n_neg_val": int((y == 0).sum()),
            "n_pos_train": int(probes.counts.get(a, {}).get("n_pos", 0)),
            "paper_ap": paper[col] if paper is not None and col is not None else None,
            "paper_n_pos_val": paper[2] if paper is not None else None,
        }
    families: dict[str, Any] = {}
    for fam, members in FAMILIES.items():
        present = [a for a in members if a in attrs]
        paper_vals = [PAPER_PROBE_AP[a][col] for a in members] if col is not None else []
        families[fam] = {
            "ap": _mean([attrs[a]["ap"] for a in present]),
            "n_attributes": len(present),
            "paper_ap": round(float(np.mean(paper_vals)), 3) if paper_vals else None,
        }
    groups: dict[str, Any] = {}
    for group, fams in FAMILY_GROUPS.items():
        present = [a for a in attrs if FAMILY_OF[a] in fams]
        groups[group] = {
            "ap": _mean([attrs[a]["ap"] for a in present]),
            "n_attributes": len(present),
            "paper_ap": PAPER_PROBE_FAMILY_AP[group][col] if col is not None else None,
        }
    return {
        "input_kind": probes.input_kind,
        "probes_hash": probes.hash,
        "n_val_objects": int(Y_val.shape[0]),
        "attributes": attrs,
        "families": families,
        "groups": groups,
        "skipped": dict(probes.skipped),
    }


def _f(x: float | None) -> str:
    return "  -  " if x is None else f"{x:.3f}"


def format_report(report: dict[str, Any]) -> str:
    """Plain-text tables of a :func:`probe_report` dict (groups, families, then attributes by family)."""
    lines = [f"Probe validation AP (input {report['input_kind']}, {report['n_val_objects']} validation objects)", ""]
    lines.append(f"{'group':<20} {'AP':>6} {'paper':>6} {'n':>3}")
    for g, r in report["groups"].items():
        lines.append(f"{g:<20} {_f(r['ap']):>6} {_f(r['paper_ap']):>6} {r['n_attributes']:>3}")
    lines += ["", f"{'family / attribute':<30} {'AP':>6} {'paper':>6} {'N+val':>6} {'paper':>6} {'N+train':>7}"]
    for fam, members in FAMILIES.items():
        fr = report["families"][fam]
        lines.append(f"{fam + ' (' + str(fr['n_attributes']) + ')':<30} {_f(fr['ap']):>6} {_f(fr['paper_ap']):>6}")
        for a in members:
            r = report["attributes"].get(a)
            if r is None:
                lines.append(f"  {a:<28} {'(no probe: ' + report['skipped'].get(a, '?') + ')'}")
                continue
            pn = "" if r["paper_n_pos_val"] is None else str(r["paper_n_pos_val"])
            lines.append(
                f"  {a:<28} {_f(r['ap']):>6} {_f(r['paper_ap']):>6} {r['n_pos_val']:>6} {pn:>6} {r['n_pos_train']:>7}"
            )
    return "\n".join(lines)

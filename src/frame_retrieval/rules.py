"""Scoring rules beside the paper's weighted mean, and per-probe Platt calibration (numpy only, issue 13).

Every rule is a function of one scene's cached score matrix ``S`` ``[n_objects, n_attrs]`` (probe scores in
[0, 1]) and a decomposition's weights; none reads anything else, so they all keep the cached-score path and the
per-query cost of a mat-vec. Notation: ``A`` the required attributes with weights ``w_a``, ``E`` the excluded
attributes with weights ``w_e``, ``W = sum_A w_a + sum_E w_e``. Each term's *evidence* is ``x_a = s_a(o)`` for a
required attribute and ``x_e = 1 - s_e(o)`` for an exclusion (negation: "not metal" is evidence of not-metal),
so exclusions and hedged weights (0.3-0.9) enter every rule the same way: as one more term with its weight.

``mean`` (the paper's rule, :func:`frame_retrieval.retrieval.score_objects`)
    ``sum w x / W``. One strong term can make up for a missing one.
``geo`` (weighted geometric mean, a product of experts with a floor)
    ``exp(sum w log max(x, floor) / W)``: the weighted geometric mean of the evidence, i.e. the ranking of the
    sum of log-evidence. A term near 0 pulls the score towards 0 whatever the others say; the floor
    (:data:`DEFAULT_FLOOR` = 0.01) keeps one confidently wrong probe from vetoing an object outright and keeps
    scores finite. A hedged term counts less because its log is multiplied by a smaller weight.
``softmin`` (weighted soft minimum)
    ``-tau log(sum (w / W) exp(-x / tau))``, temperature :data:`DEFAULT_TAU` = 0.1. It tends to the weighted
    mean as ``tau -> inf`` and to the minimum over terms as ``tau -> 0``: the score is about the weakest term.
    A hedged term's weakness costs less: lowering its weight from 1 to 0.3 raises the score by at most
    ``tau log(1/0.3)``.
``cover`` (ours: evidence coverage, aimed at the near-misses that win under ``mean``)
    ``n_cover + mean``, where ``n_cover = sum_{x >= 1/2} w / W`` is the weight share of the terms whose
    evidence says "yes" (``x >= 0.5``). It ranks first by how much of the query an object satisfies and only
    then by the paper's mean, so an object with every term above 0.5 always beats one that fails a term, however
    confident it is on the rest (the failure mode issue 13 describes: two very confident terms and one failed
    term). It is meaningful on calibrated scores (0.5 is then a probability). The measured near-miss analysis
    (docs/benchmarks.md) found that the winning near-misses mostly do *not* fail a term at the probe level,
    which is why this rule does not help.

Calibration (``cal-*`` rules): per-probe Platt scaling, ``p = sigmoid(a * logit(s) + b)``, fitted per attribute by
maximum likelihood on the labels of the validation split's objects (Platt's smoothed targets), with
:class:`PlattCalibration`. It is monotone per attribute, so a one-attribute query ranks exactly as without it;
what changes is how attributes weigh against each other. At query time it costs one affine map and a sigmoid on
the query's columns only.

All rules rank ties by row index (the scene's order), as the paper's rule does.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frame_retrieval.retrieval import DecompositionLike, usable_terms

#: Floor of the geometric-mean rule: evidence below it counts as this value (fixed a priori, not tuned).
DEFAULT_FLOOR = 0.01
#: Temperature of the soft-min rule, in evidence units (fixed a priori, not tuned).
DEFAULT_TAU = 0.1
#: Evidence at or above this counts as covered in the ``cover`` rule.
COVER_THRESHOLD = 0.5
#: Probabilities are clipped to [EPS, 1 - EPS] before a logit.
EPS = 1e-6

#: Calibration file format tag.
CALIBRATION_FORMAT = "frame-calibration/1"


def evidence_terms(
    S: np.ndarray, columns: Sequence[str], decomposition: DecompositionLike
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The per-term evidence ``X`` ``[n_objects, n_terms]`` (float64) and weights ``w`` ``[n_terms]``.

    Required attributes give ``x = s_a(o)``, exclusions ``x = 1 - s_e(o)``. Attributes without a column, and
    weights that are not positive and finite, are left out (as :func:`frame_retrieval.retrieval.usable_terms`).

    Returns:
        (X, w, the term labels: attribute names, exclusions as ``"not <attr>"``).

    Raises:
        ValueError: when ``S`` does not have one column per attribute, or no term is left.
    """
    S = np.asarray(S)
    if S.ndim != 2 or S.shape[1] != len(columns):
        raise ValueError(f"S must be [n_objects, {len(columns)}] (one column per attribute); got shape {S.shape}.")
    weights, exclusions, _ = usable_terms(columns, decomposition)
    if not weights and not exclusions:
        raise ValueError("The decomposition has no attribute with a probe and a positive weight; nothing to score.")
    col = {a: j for j, a in enumerate(columns)}
    idx = [col[a] for a in weights] + [col[a] for a in exclusions]
    X = S[:, idx].astype(np.float64)
    n_req = len(weights)
    if exclusions:
        X[:, n_req:] = 1.0 - X[:, n_req:]
    w = np.array(list(weights.values()) + list(exclusions.values()), dtype=np.float64)
    labels = list(weights) + [f"not {a}" for a in exclusions]
    return X, w, labels


def rule_mean(X: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The paper's rule on evidence ``X`` ``[n, k]``: ``X @ w / sum(w)`` ``[n]``."""
    out: np.ndarray = X @ w / float(w.sum())
    return out


def rule_geo(X: np.ndarray, w: np.ndarray, floor: float = DEFAULT_FLOOR) -> np.ndarray:
    """Weighted geometric mean with a floor: ``exp(sum w log max(x, floor) / sum w)`` ``[n]``, in [floor, 1]."""
    if not 0.0 < floor < 1.0:
        raise ValueError(f"floor must be in (0, 1); got {floor!r}.")
    out: np.ndarray = np.exp(np.log(np.maximum(X, floor)) @ w / float(w.sum()))
    return out


def rule_softmin(X: np.ndarray, w: np.ndarray, tau: float = DEFAULT_TAU) -> np.ndarray:
    """Weighted soft minimum ``-tau log(sum (w / W) exp(-x / tau))`` ``[n]`` (stable: shifted by the row min)."""
    if not tau > 0.0:
        raise ValueError(f"tau must be positive; got {tau!r}.")
    m = X.min(axis=1, keepdims=True)
    z = np.exp(-(X - m) / tau) @ (w / float(w.sum()))
    out: np.ndarray = m[:, 0] - tau * np.log(z)
    return out


def rule_cover(X: np.ndarray, w: np.ndarray, threshold: float = COVER_THRESHOLD) -> np.ndarray:
    """Coverage first, then the mean: ``(sum_{x >= t} w) / W + mean`` ``[n]``, in [0, 2]."""
    W = float(w.sum())
    covered = np.greater_equal(X, threshold).astype(np.float64)
    out: np.ndarray = covered @ w / W + X @ w / W
    return out


@dataclass(frozen=True)
class Rule:
    """A named scoring rule: ``fn(X [n, k], w [k]) -> scores [n]``, and whether it calibrates first."""

    name: str
    combine: Callable[[np.ndarray, np.ndarray], np.ndarray]
    calibrated: bool
    description: str


#: The registered rules, by name (``mean`` is the paper's).
RULES: dict[str, Rule] = {
    r.name: r
    for r in (
        Rule("mean", rule_mean, False, "the paper's weighted mean of evidence"),
        Rule("geo", rule_geo, False, "weighted geometric mean (product of experts), floor 0.01"),
        Rule("softmin", rule_softmin, False, "weighted soft minimum, tau 0.1"),
        Rule("cal", rule_mean, True, "Platt-calibrated probes, then the paper's weighted mean"),
        Rule("calgeo", rule_geo, True, "Platt-calibrated probes, then the weighted geometric mean (floor 0.01)"),
        Rule("calsoftmin", rule_softmin, True, "Platt-calibrated probes, then the weighted soft minimum (tau 0.1)"),
        Rule("calcover", rule_cover, True, "Platt-calibrated probes, then evidence coverage (x >= 0.5) before the mean"),
    )
}


def get_rule(name: str) -> Rule:
    """The :class:`Rule` called ``name``; a ValueError lists the rules otherwise."""
    if name not in RULES:
        raise ValueError(f"Unknown scoring rule {name!r}; the rules are: {', '.join(RULES)}.")
    return RULES[name]


def score_with_rule(
    S: np.ndarray,
    columns: Sequence[str],
    decomposition: DecompositionLike,
    rule: str | Rule = "mean",
    calibration: PlattCalibration | None = None,
) -> np.ndarray:
    """Score every object of a scene with ``rule``: ``[n_objects]`` float64.

    Args:
        S: ``[n_objects, len(columns)]`` cached probe scores in [0, 1].
        columns: the attribute of each column.
        decomposition: weights (and exclusions); attributes without a column are ignored.
        rule: a rule name of :data:`RULES` or a :class:`Rule`.
        calibration: the Platt maps; required by the calibrated rules, ignored by the others.

    Raises:
        ValueError: no usable term, a calibrated rule without calibration, or a bad ``S``.
    """
    r = get_rule(rule) if isinstance(rule, str) else rule
    if r.calibrated:
        if calibration is None:
            raise ValueError(f"Rule {r.name!r} calibrates the probes first; pass calibration=PlattCalibration(...).")
        S = np.asarray(S)
        if S.ndim != 2 or S.shape[1] != len(columns):
            raise ValueError(f"S must be [n_objects, {len(columns)}] (one column per attribute); got shape {S.shape}.")
        weights, exclusions, _ = usable_terms(columns, decomposition)
        used = list(weights) + [a for a in exclusions if a not in weights]
        col = {a: j for j, a in enumerate(columns)}
        S = calibration.apply(S[:, [col[a] for a in used]], used)  # only the query's columns: [n_objects, k]
        columns = used
    X, w, _ = evidence_terms(S, columns, decomposition)
    return r.combine(X, w)


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), EPS, 1.0 - EPS)
    out: np.ndarray = np.log(p) - np.log1p(-p)
    return out


def _sigmoid(z: np.ndarray) -> np.ndarray:
    out: np.ndarray = 0.5 * (1.0 + np.tanh(0.5 * z))
    return out


def fit_platt(scores: np.ndarray, labels: np.ndarray, iterations: int = 100) -> tuple[float, float]:
    """Platt's maximum-likelihood fit of ``p = sigmoid(a * logit(s) + b)`` on one attribute (Newton's method).

    Uses Platt's smoothed targets ``(n_pos + 1) / (n_pos + 2)`` and ``1 / (n_neg + 2)`` so a perfectly separated
    attribute gets a finite slope, and a small ridge (1e-6) on the Hessian.

    Args:
        scores: ``[n]`` probe scores in [0, 1].
        labels: ``[n]`` booleans (True positive).

    Returns:
        ``(a, b)``.

    Raises:
        ValueError: when the labels have no positive or no negative.
    """
    y = np.asarray(labels, dtype=bool)
    z = _logit(np.asarray(scores))
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        raise ValueError(f"Platt calibration needs positives and negatives; got {n_pos} positive, {n_neg} negative.")
    t = np.where(y, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))
    a, b = 1.0, 0.0
    prev = math.inf
    for _ in range(iterations):
        p = _sigmoid(a * z + b)
        g = p - t
        grad = np.array([g @ z, g.sum()])
        h = p * (1.0 - p)
        H = np.array([[h @ (z * z), h @ z], [h @ z, h.sum()]]) + 1e-6 * np.eye(2)
        step = np.linalg.solve(H, grad)
        # backtracking on the negative log-likelihood keeps Newton stable far from the optimum
        pc = np.clip(p, 1e-12, 1 - 1e-12)
        nll = -float(t @ np.log(pc) + (1 - t) @ np.log1p(-pc))
        lam = 1.0
        while lam > 1e-4:
            a2, b2 = a - lam * step[0], b - lam * step[1]
            p2 = np.clip(_sigmoid(a2 * z + b2), 1e-12, 1 - 1e-12)
            nll2 = -float(t @ np.log(p2) + (1 - t) @ np.log1p(-p2))
            if nll2 <= nll:
                break
            lam *= 0.5
        a, b = a - lam * step[0], b - lam * step[1]
        if abs(prev - nll) < 1e-10 * max(1.0, abs(nll)):
            break
        prev = nll
    return float(a), float(b)


@dataclass(frozen=True)
class PlattCalibration:
    """Per-attribute Platt maps ``p = sigmoid(a * logit(s) + b)``, fitted on validation labels.

    Attributes:
        params: attribute -> ``(a, b)``; an attribute not listed (no validation positive or negative) is left as is.
        probes_hash: the hash of the probes the maps were fitted on (a map is only valid for those probes).
        n_val_objects: validation objects the maps were fitted on.
        skipped: attribute -> why it has no map.
    """

    params: dict[str, tuple[float, float]]
    probes_hash: str = ""
    n_val_objects: int = 0
    skipped: dict[str, str] = field(default_factory=dict)

    @classmethod
    def fit(
        cls, S_val: np.ndarray, Y_val: np.ndarray, columns: Sequence[str], probes_hash: str = ""
    ) -> PlattCalibration:
        """Fit one map per column.

        Args:
            S_val: ``[n_val, len(columns)]`` probe scores of the validation objects.
            Y_val: ``[n_val, len(columns)]`` labels 1 / 0 / -1 (unknown labels are left out of that attribute's fit).
            columns: the attribute of each column.
        """
        S_val, Y_val = np.asarray(S_val), np.asarray(Y_val)
        if S_val.shape != Y_val.shape or S_val.ndim != 2 or S_val.shape[1] != len(columns):
            raise ValueError(
                f"S_val and Y_val must both be [n_val, {len(columns)}]; got {S_val.shape} and {Y_val.shape}."
            )
        params: dict[str, tuple[float, float]] = {}
        skipped: dict[str, str] = {}
        for j, a in enumerate(columns):
            known = Y_val[:, j] != -1
            y = Y_val[known, j] == 1
            if y.all() or not y.any():
                skipped[a] = f"{int(y.sum())} positive and {int((~y).sum())} negative validation objects"
                continue
            params[a] = fit_platt(S_val[known, j], y)
        return cls(params=params, probes_hash=probes_hash, n_val_objects=int(S_val.shape[0]), skipped=skipped)

    def apply(self, S: np.ndarray, columns: Sequence[str]) -> np.ndarray:
        """Calibrated scores ``[n, len(columns)]`` float64 for raw scores ``S`` ``[n, len(columns)]``."""
        S = np.asarray(S, dtype=np.float64)
        if S.ndim != 2 or S.shape[1] != len(columns):
            raise ValueError(f"S must be [n, {len(columns)}]; got shape {S.shape}.")
        ab = np.array([self.params.get(a, (1.0, 0.0)) for a in columns], dtype=np.float64).reshape(-1, 2)
        return _sigmoid(_logit(S) * ab[:, 0] + ab[:, 1])

    def to_json(self) -> dict[str, Any]:
        return {
            "format": CALIBRATION_FORMAT,
            "kind": "platt",
            "probes_hash": self.probes_hash,
            "n_val_objects": self.n_val_objects,
            "params": {a: [a_b[0], a_b[1]] for a, a_b in self.params.items()},
            "skipped": dict(self.skipped),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any], where: str = "calibration") -> PlattCalibration:
        """Read :meth:`to_json`'s dict; a ValueError names ``where`` and the bad field."""
        if not isinstance(doc, Mapping) or doc.get("format") != CALIBRATION_FORMAT:
            raise ValueError(f"{where}: not a {CALIBRATION_FORMAT} file; delete it and it is refitted.")
        raw = doc.get("params")
        if not isinstance(raw, Mapping):
            raise ValueError(f"{where}: 'params' must be an object of attribute -> [a, b]; delete the file to refit.")
        params: dict[str, tuple[float, float]] = {}
        for a, v in raw.items():
            if (not isinstance(v, list) or len(v) != 2 or not all(isinstance(x, int | float) for x in v)
                    or not all(math.isfinite(float(x)) for x in v)):
                raise ValueError(f"{where}: params[{a!r}] must be two finite numbers [a, b]; delete the file to refit.")
            params[str(a)] = (float(v[0]), float(v[1]))
        return cls(params=params, probes_hash=str(doc.get("probes_hash", "")),
                   n_val_objects=int(doc.get("n_val_objects", 0)), skipped=dict(doc.get("skipped", {})))

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1, sort_keys=True) + "\n"


__all__ = [
    "COVER_THRESHOLD",
    "DEFAULT_FLOOR",
    "DEFAULT_TAU",
    "RULES",
    "PlattCalibration",
    "Rule",
    "evidence_terms",
    "fit_platt",
    "get_rule",
    "rule_cover",
    "rule_geo",
    "rule_mean",
    "rule_softmin",
    "score_with_rule",
]

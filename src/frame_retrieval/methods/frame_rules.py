"""FRAME with other scoring rules over the same probes and cached evidence (issue 13; beyond the paper).

Each method here is its paper-rule sibling (``frame-vis``, ``frame-vt``, ``frame-t``) with the weighted mean
replaced by one rule of :mod:`frame_retrieval.rules`; it trains nothing new: :func:`~frame_retrieval.methods.frame.
fit_probes` finds the sibling's probes in the run's probe cache (same memory, pool, input kind and probe config), and
the calibrated rules fit only per-probe Platt maps (two numbers per attribute) on the validation split's objects,
cached beside the probes (``<probes_dir>/calibration/<kind>-<probes hash>.json``). Names are
``frame-<rule>-<kind>``:

=======================  ===============================================================================
rule                     what it is (see :mod:`frame_retrieval.rules` for the formulas)
=======================  ===============================================================================
``geo``                  weighted geometric mean of evidence (product of experts), floor 0.01
``softmin``              weighted soft minimum, tau 0.1
``cal``                  Platt-calibrated probes, then the paper's weighted mean
``calgeo``               Platt-calibrated probes, then the geometric mean
``calsoftmin``           Platt-calibrated probes, then the soft minimum
``calcover``             Platt-calibrated probes, then evidence coverage (terms with x >= 0.5) before the mean
=======================  ===============================================================================

Exclusions enter every rule as ``1 - s_e`` with their weight; hedged weights as smaller weights.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from frame_retrieval.methods.base import TrainingData
from frame_retrieval.methods.frame import REGISTRY_INPUT_KINDS, FrameRetriever, probe_needs
from frame_retrieval.methods.registry import ATTRIBUTE_COMPOSITIONAL, register
from frame_retrieval.rules import PlattCalibration, get_rule

logger = logging.getLogger(__name__)

#: Rules registered as methods, in report order.
RULE_METHODS: tuple[str, ...] = ("geo", "softmin", "cal", "calgeo", "calsoftmin", "calcover")
_KINDS = {"vis": "FRAME-Vis", "vt": "FRAME-VT", "t": "FRAME-T"}
_CAL_MEMO: dict[tuple[str, tuple[str, ...]], PlattCalibration] = {}


def fit_calibration(train: TrainingData, probes: Any, input_kind: str) -> PlattCalibration:
    """Platt maps of ``probes`` fitted on the labels of every object of the protocol's validation scenes.

    Cached in memory and, when the run has a probe cache, in ``<probes_dir>/calibration/``; a cached file for other
    probes or an unreadable one is refitted (and replaced).
    """
    from frame_retrieval._io import atomic_write_text
    from frame_retrieval.probes.pipeline import collect_inputs
    from frame_retrieval.vocab import ATTRIBUTE_INDEX

    protocol, store = train.protocol, train.store
    if protocol is None or store is None:
        raise ValueError("Calibrated FRAME rules need TrainingData.protocol and .store (validation labels).")
    val_ids = tuple(protocol.splits.get("val", ()))
    if not val_ids:
        raise ValueError("Calibrated FRAME rules need a validation split (its objects' labels fit the Platt maps).")
    memo_key = (probes.hash, val_ids)
    probes_dir = train.resources.probes_dir
    path = probes_dir / "calibration" / f"{input_kind}-{probes.hash[:16]}.json" if probes_dir is not None else None
    if memo_key in _CAL_MEMO:
        # Fitted earlier in this process (e.g. for the same probes in another run folder): still leave the
        # cached file beside this run's probes, as a first fit would.
        cal = _CAL_MEMO[memo_key]
        if path is not None and not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(path, cal.dumps())
        return cal
    if path is not None and path.is_file():
        import json

        try:
            cal = PlattCalibration.from_json(json.loads(path.read_text(encoding="utf-8")), where=str(path))
            if cal.probes_hash == probes.hash:
                _CAL_MEMO[memo_key] = cal
                return cal
        except (ValueError, UnicodeDecodeError) as exc:
            logger.warning("refitting the calibration: %s", exc)
    X_val, Y_val, _ = collect_inputs(store, list(val_ids), input_kind, None, False)
    columns = list(probes.attributes)
    S_val = probes.predict(X_val)
    Y = Y_val[:, [ATTRIBUTE_INDEX[a] for a in columns]]
    cal = PlattCalibration.fit(S_val, Y, columns, probes_hash=probes.hash)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, cal.dumps())
    _CAL_MEMO[memo_key] = cal
    return cal


class FrameRuleRetriever(FrameRetriever):
    """FRAME with the scoring rule ``rule`` (:data:`frame_retrieval.rules.RULES`) instead of the weighted mean.

    Args:
        rule: a rule name (``"geo"``, ``"softmin"``, ``"cal"``, ``"calgeo"``, ``"calsoftmin"``, ``"calcover"``).
        input_kind, decomposer, name, epochs: as :class:`~frame_retrieval.methods.frame.FrameRetriever`.
    """

    def __init__(self, rule: str = "geo", input_kind: str = "vis", decomposer: str = "lexicon",
                 name: str = "frame-geo-vis", epochs: int | None = None) -> None:
        super().__init__(input_kind=input_kind, decomposer=decomposer, name=name, epochs=epochs)
        self.rule = rule

    def fit(self, train: TrainingData) -> FrameRuleRetriever:
        self.rule_ = get_rule(self.rule)
        super().fit(train)
        self.calibration_ = fit_calibration(train, self.probes_, self.input_kind) if self.rule_.calibrated else None
        return self

    def _score(self, S: np.ndarray, decomposition: Any) -> np.ndarray:
        """Scores ``[n_objects]`` from ``S`` ``[n_objects, len(columns_)]`` with this method's rule (and calibration)."""
        from frame_retrieval.rules import score_with_rule

        return score_with_rule(S, self.columns_, decomposition, self.rule_, self.calibration_)


def _factory(rule: str, input_kind: str, name: str) -> Any:
    def make(**kwargs: Any) -> FrameRuleRetriever:
        kwargs.setdefault("rule", rule)
        kwargs.setdefault("input_kind", input_kind)
        kwargs.setdefault("name", name)
        return FrameRuleRetriever(**kwargs)

    return make


def method_name(rule: str, input_kind: str) -> str:
    """The registry name of ``rule`` on ``input_kind``: ``frame-<rule>-<kind>`` (``frame-calgeo-vis``)."""
    return f"frame-{rule}-{input_kind}"


for _kind, _paper in _KINDS.items():
    for _rule in RULE_METHODS:
        _name = method_name(_rule, _kind)
        register(_name, _factory(_rule, _kind, _name), ATTRIBUTE_COMPOSITIONAL, f"{_paper} ({_rule})",
                 f"{_paper} probes and cache, scored by the {_rule!r} rule: {get_rule(_rule).description} (ours)",
                 needs=probe_needs(_kind), input_kind=REGISTRY_INPUT_KINDS[_kind])

"""Probe training configuration (appendix A of the paper)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from frame_retrieval.vocab import MIN_POSITIVES


@dataclass(frozen=True)
class ProbeConfig:
    """Hyper-parameters of the per-attribute MLP probes; defaults are the paper's (appendix A, table 6).

    Attributes:
        hidden: hidden layer sizes (paper: 256, 128).
        dropout: dropout probability after each hidden layer (paper: 0.3, 0.2).
        epochs: training epochs; the final-epoch weights are kept (paper: 80).
        batch_size: minibatch size (paper: 512).
        lr: Adam learning rate (paper: 1e-3).
        weight_decay: Adam (L2) weight decay (paper: 1e-5).
        min_positives: an attribute gets a probe only with at least this many known positive training objects (paper: 30).
        seed: base seed; each attribute derives its own init/dropout stream from it and its name.
    """

    hidden: tuple[int, int] = (256, 128)
    dropout: tuple[float, float] = (0.3, 0.2)
    epochs: int = 80
    batch_size: int = 512
    lr: float = 1e-3
    weight_decay: float = 1e-5
    min_positives: int = MIN_POSITIVES
    seed: int = 0

    def __post_init__(self) -> None:
        if len(self.hidden) != 2 or any(not isinstance(h, int) or h < 1 for h in self.hidden):
            raise ValueError(
                f"ProbeConfig.hidden must be two positive integers (paper: (256, 128)). Got {self.hidden!r}."
            )
        if len(self.dropout) != 2 or any(not 0.0 <= float(p) < 1.0 for p in self.dropout):
            raise ValueError(
                f"ProbeConfig.dropout must be two probabilities in [0, 1) (paper: (0.3, 0.2)). Got {self.dropout!r}."
            )
        for name in ("epochs", "batch_size", "min_positives"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ProbeConfig.{name} must be a positive integer. Got {value!r}.")
        if not self.lr > 0:
            raise ValueError(f"ProbeConfig.lr must be > 0 (paper: 1e-3). Got {self.lr!r}.")
        if not self.weight_decay >= 0:
            raise ValueError(f"ProbeConfig.weight_decay must be >= 0 (paper: 1e-5). Got {self.weight_decay!r}.")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"ProbeConfig.seed must be a non-negative integer. Got {self.seed!r}.")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (tuples become lists)."""
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["dropout"] = list(self.dropout)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ProbeConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        names = {f.name for f in fields(cls)}
        extra = sorted(set(d) - names)
        if extra:
            raise ValueError(f"Unknown ProbeConfig field(s) {extra}; allowed: {sorted(names)}.")
        kw = dict(d)
        if "hidden" in kw:
            kw["hidden"] = tuple(int(h) for h in kw["hidden"])
        if "dropout" in kw:
            kw["dropout"] = tuple(float(p) for p in kw["dropout"])
        return cls(**kw)

"""The training loop shared by BiEncoder and CrossEncoder (paper appendix B), and export to numpy.

torch is imported inside the functions (the package rule: importing a method module imports numpy only).

Schedule (both methods): Adam (lr 1e-3, weight decay 5e-4), cosine annealing with ``T_max = epochs`` stepped once
per epoch, batch size 1024, binary cross-entropy with logits, a fixed number of epochs, final-epoch weights. Each
epoch draws its samples with :func:`~frame_retrieval.methods._baselines.sample_epoch` and shuffles them, from one
numpy Generator seeded by the run seed; torch (initialisation, dropout) is seeded with the same seed and runs with
deterministic algorithms, so the same seed gives the same weights.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from frame_retrieval._deps import install_hint, require
from frame_retrieval.methods._baselines import TrainingUnits, sample_epoch

logger = logging.getLogger(__name__)

INSTALL_HINT = install_hint("train")


def require_torch() -> Any:
    """Import torch or fail with :class:`frame_retrieval._deps.MissingDependencyError` (the install hint)."""
    return require("torch", "train", "the learned baselines")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (the paper's values are the defaults).

    Attributes:
        epochs: fixed number of epochs; the final epoch's weights are kept (the paper's 60: the one default of both
            learned baselines, see :mod:`frame_retrieval.methods.settings` for the precedence).
        batch_size: samples per optimiser step.
        lr: Adam learning rate (cosine-annealed to 0 over ``epochs``).
        weight_decay: Adam (L2) weight decay.
        dropout: dropout after each hidden layer.
        seed: seeds torch and the numpy sampling Generator.
        threads: torch CPU threads during training (None: leave torch's setting).
    """

    epochs: int = 60
    batch_size: int = 1024
    lr: float = 1e-3
    weight_decay: float = 5e-4
    dropout: float = 0.3
    seed: int = 0
    threads: int | None = None

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"TrainConfig.{name} must be an integer >= 1; got {v!r}.")
        if not (0.0 <= self.dropout < 1.0):
            raise ValueError(f"TrainConfig.dropout must be in [0, 1); got {self.dropout!r}.")
        if self.lr <= 0 or self.weight_decay < 0:
            raise ValueError(f"TrainConfig needs lr > 0 and weight_decay >= 0; got {self.lr!r}, {self.weight_decay!r}.")
        if self.threads is not None and (isinstance(self.threads, bool) or int(self.threads) < 1):
            raise ValueError(f"TrainConfig.threads must be None or an integer >= 1; got {self.threads!r}.")


@contextlib.contextmanager
def torch_session(seed: int, threads: int | None) -> Iterator[Any]:
    """Seed torch, switch on deterministic algorithms and set the thread count; restore all of it afterwards."""
    torch = require_torch()
    old_threads = torch.get_num_threads()
    old_det = torch.are_deterministic_algorithms_enabled()
    old_state = torch.random.get_rng_state()
    try:
        if threads is not None:
            torch.set_num_threads(int(threads))
        torch.use_deterministic_algorithms(True)
        torch.manual_seed(int(seed))
        yield torch
    finally:
        torch.set_num_threads(old_threads)
        torch.use_deterministic_algorithms(old_det)
        torch.random.set_rng_state(old_state)


def mlp(torch: Any, dims: tuple[int, ...], dropout: float) -> Any:
    """``Linear -> ReLU -> Dropout`` for each hidden layer, then a final ``Linear`` (``dims = (d_in, ..., d_out)``)."""
    nn = torch.nn
    layers: list[Any] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers += [nn.ReLU(), nn.Dropout(dropout)]
    return nn.Sequential(*layers)


def export_mlp(seq: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """The linear layers of a ``Sequential`` as numpy ``(W [d_in, d_out], b [d_out])`` float32 pairs."""
    torch = require_torch()
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for m in seq:
        if isinstance(m, torch.nn.Linear):
            w = m.weight.detach().cpu().numpy().T.astype(np.float32)
            b = m.bias.detach().cpu().numpy().astype(np.float32)
            out.append((np.ascontiguousarray(w), b))
    return out


def train_loop(
    model: Any,
    logits: Callable[[Any, Any], Any],
    data: TrainingUnits,
    cfg: TrainConfig,
    desc: str,
    progress: bool = True,
) -> list[float]:
    """Train ``model`` on the units of ``data`` (call inside :func:`torch_session`).

    Args:
        model: a ``torch.nn.Module`` holding every trainable parameter.
        logits: ``(q [b, d_q], x [b, d_obj]) -> [b]`` relevance logits (float tensors).
        data: the training units and their feature matrices.
        cfg: the schedule.
        desc: progress-bar label.
        progress: report progress (a bar on a terminal, plain lines in a log).

    Returns:
        The mean training loss of each epoch, ``[epochs]``.
    """
    torch = require_torch()
    from frame_retrieval._progress import Progress

    F = torch.nn.functional
    Q = torch.from_numpy(np.ascontiguousarray(data.Q, dtype=np.float32))
    X = torch.from_numpy(np.ascontiguousarray(data.X, dtype=np.float32))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    rng = np.random.default_rng([cfg.seed, 0xB5E])
    losses: list[float] = []
    bar = Progress(cfg.epochs, desc, "epoch", enabled=progress)
    model.train()
    for _ in range(cfg.epochs):
        qi, oi, y = sample_epoch(data.units, rng)
        order = rng.permutation(len(y))
        qi_t = torch.from_numpy(qi[order])
        oi_t = torch.from_numpy(oi[order])
        y_t = torch.from_numpy(y[order])
        total, n = 0.0, 0
        for start in range(0, len(order), cfg.batch_size):
            sl = slice(start, start + cfg.batch_size)
            out = logits(Q[qi_t[sl]], X[oi_t[sl]])
            loss = F.binary_cross_entropy_with_logits(out, y_t[sl])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * int(y_t[sl].shape[0])
            n += int(y_t[sl].shape[0])
        sched.step()
        losses.append(total / max(n, 1))
        bar.set_postfix(loss=f"{losses[-1]:.4f}")
        bar.update(1)
    bar.close()
    model.eval()
    logger.info("%s: %d epochs, final loss %.4f", desc, cfg.epochs, losses[-1] if losses else float("nan"))
    return losses


__all__ = ["INSTALL_HINT", "TrainConfig", "export_mlp", "mlp", "require_torch", "torch_session", "train_loop"]

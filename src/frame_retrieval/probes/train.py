"""Probe training in torch: all attributes in one batched model, and a plain per-attribute reference loop.

Each attribute's probe behaves exactly like an independently trained one (appendix A: the probes are independent):

- **init**: attribute ``a`` draws its weights from its own generator, seeded by ``attribute_seed(seed, a)``
  (a sha256 of the base seed and the attribute name), in the order W1, b1, W2, b2, W3, b3, with PyTorch's
  ``nn.Linear`` default distribution U(-1/sqrt(fan_in), 1/sqrt(fan_in));
- **dropout**: the same per-attribute generator then draws the dropout masks, layer 1 then layer 2 for every
  minibatch, in both code paths (inverted dropout: keep with probability 1-p, scale by 1/(1-p));
- **minibatches**: one data generator seeded by ``seed`` draws one permutation per epoch, shared by every attribute
  (an independent probe trained with the same seed sees the same batches); the last partial batch is kept;
- **loss**: BCE with logits with the attribute's own ``pos_weight = N_neg / N_pos``, averaged over the batch rows whose
  label for that attribute is known (-1 = unknown is masked out); the batched model sums these per-attribute means, so
  no gradient couples two attributes;
- **optimiser**: Adam (lr, L2 weight decay) and cosine annealing (T_max = epochs, stepped per epoch) act per parameter
  element, so one optimiser over the stacked tensors equals one optimiser per attribute.

Only matmul summation order differs between the two paths, so scores agree to float tolerance
(``scripts/bench_probes.py`` measures it; ``tests/test_probes.py`` checks it).
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from frame_retrieval.probes.config import ProbeConfig
from frame_retrieval.probes.model import ProbeSet
from frame_retrieval.vocab import ATTRIBUTES, N_ATTRIBUTES

if TYPE_CHECKING:
    import torch

logger = logging.getLogger(__name__)

def _torch() -> Any:
    from frame_retrieval._deps import require

    return require("torch", "train", "probe training")


def attribute_seed(seed: int, attribute: str) -> int:
    """The seed of attribute ``attribute``'s own random stream (init and dropout), derived from ``seed``."""
    digest = hashlib.sha256(f"frame-probe:{seed}:{attribute}".encode()).digest()
    return int.from_bytes(digest[:8], "little") & (2**63 - 1)


def data_hash(X: np.ndarray, Y: np.ndarray) -> str:
    """sha256 (hex) of the training inputs ``[n, d]`` float32 and labels ``[n, 47]`` int8."""
    h = hashlib.sha256()
    for arr in (np.ascontiguousarray(X, dtype=np.float32), np.ascontiguousarray(Y, dtype=np.int8)):
        h.update(f"{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def label_counts(Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Known positives and negatives per column of ``Y`` ``[n, k]`` (1/0/-1): two ``[k]`` int arrays."""
    return (Y == 1).sum(axis=0).astype(np.int64), (Y == 0).sum(axis=0).astype(np.int64)


def eligible_attributes(
    Y: np.ndarray, min_positives: int, attributes: Sequence[str] = ATTRIBUTES
) -> tuple[list[str], dict[str, dict[str, int]], dict[str, str]]:
    """Apply the inclusion rule: >= ``min_positives`` known positives (and >= 1 known negative).

    Returns (eligible attributes in vocabulary order, counts for every attribute, skipped attribute -> reason).
    """
    n_pos, n_neg = label_counts(Y)
    eligible: list[str] = []
    counts: dict[str, dict[str, int]] = {}
    skipped: dict[str, str] = {}
    for j, a in enumerate(attributes):
        counts[a] = {"n_pos": int(n_pos[j]), "n_neg": int(n_neg[j])}
        if n_pos[j] < min_positives:
            skipped[a] = f"{int(n_pos[j])} positive training objects < {min_positives}"
        elif n_neg[j] < 1:
            skipped[a] = "no known negative training object"
        else:
            eligible.append(a)
    return eligible, counts, skipped


def _check_xy(X: np.ndarray, Y: np.ndarray, n_cols: int | None) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X)
    Y = np.asarray(Y)
    if X.ndim != 2 or X.shape[0] < 1:
        raise ValueError(f"X must be [n, d] with n >= 1; got shape {X.shape}.")
    if not np.isfinite(X).all():
        raise ValueError("X contains NaN or inf; clean the embeddings before training probes.")
    if Y.shape[0] != X.shape[0] or (n_cols is not None and (Y.ndim != 2 or Y.shape[1] != n_cols)):
        want = f"[{X.shape[0]}, {n_cols}]" if n_cols is not None else f"[{X.shape[0]}]"
        raise ValueError(f"Y must be {want} int8 labels (1/0/-1 unknown); got shape {Y.shape}.")
    bad = ~np.isin(Y, (-1, 0, 1))
    if bad.any():
        raise ValueError(f"Y may only hold 1 (positive), 0 (negative) and -1 (unknown); found {np.unique(Y[bad])[:5]}.")
    return np.ascontiguousarray(X, dtype=np.float32), np.ascontiguousarray(Y, dtype=np.int8)


def _init_params(d: int, h1: int, h2: int, gen: torch.Generator) -> list[torch.Tensor]:
    """One probe's (W1 [d,h1], b1 [h1], W2 [h1,h2], b2 [h2], W3 [h2,1], b3 [1]) from ``gen``: nn.Linear's default law."""
    torch = _torch()
    out = []
    for fan_in, fan_out in ((d, h1), (h1, h2), (h2, 1)):
        bound = 1.0 / float(np.sqrt(fan_in))
        out.append((torch.rand(fan_in, fan_out, generator=gen) * 2 - 1) * bound)
        out.append((torch.rand(fan_out, generator=gen) * 2 - 1) * bound)
    return out


def _dropout_mask(shape: tuple[int, ...], p: float, gen: torch.Generator, dtype: Any = None) -> torch.Tensor:
    """Inverted-dropout multiplier ``shape``: 0 with probability p, else 1/(1-p)."""
    torch = _torch()
    return (torch.rand(*shape, generator=gen) >= p).to(dtype or torch.float32) * (1.0 / (1.0 - p))


def _torch_dtype(dtype: str) -> Any:
    torch = _torch()
    if dtype not in ("float32", "float64"):
        raise ValueError(f"dtype must be 'float32' (default) or 'float64' (for exactness checks); got {dtype!r}.")
    return torch.float64 if dtype == "float64" else torch.float32


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from frame_retrieval._progress import Progress

    return Progress(total, desc, "epoch", enabled)


def _batched_params(torch: Any, cfg: ProbeConfig, attrs: Sequence[str], d: int, tdt: Any) -> tuple[list[Any], list[Any]]:
    """(one Generator per attribute, the stacked parameters ``[W1 [d, A, h1], b1, W2, b2, W3, b3 [A, 1]]``).

    Each attribute's initial weights come from its own Generator (:func:`attribute_seed`), exactly as an
    independently trained probe's. W1 is held as ``[d, A, h1]`` so that layer 1 is one GEMM
    ``[b, d] @ [d, A*h1]`` with no weight copy per step.
    """
    h1, h2 = cfg.hidden
    gens = [torch.Generator().manual_seed(attribute_seed(cfg.seed, a)) for a in attrs]
    per = [_init_params(d, h1, h2, g) for g in gens]
    params = [torch.stack([pa[i] for pa in per]).to(tdt).requires_grad_(True) for i in range(6)]
    params[5] = params[5].detach().reshape(len(attrs), 1).requires_grad_(True)  # b3 [A, 1]
    params[0] = torch.stack([pa[0] for pa in per], dim=1).to(tdt).contiguous().requires_grad_(True)
    return gens, params


def _batched_logits(torch: Any, xb: Any, params: Sequence[Any], gens: Sequence[Any], cfg: ProbeConfig,
                    tdt: Any) -> Any:
    """Logits ``[A, b]`` of every probe on the batch ``xb`` ``[b, d]``, with each attribute's dropout masks drawn
    from its own Generator (layer-1 mask, then layer-2 mask, attribute by attribute)."""
    W1, b1, W2, b2, W3, b3 = params
    h1, h2 = cfg.hidden
    p1, p2 = cfg.dropout
    b, d = int(xb.shape[0]), int(xb.shape[1])
    n_a = len(gens)
    h = (xb @ W1.view(d, n_a * h1)).view(b, n_a, h1).transpose(0, 1) + b1[:, None, :]  # [A, b, h1]
    h = torch.relu(h)
    if p1 > 0 or p2 > 0:
        m1, m2 = [], []
        for g in gens:
            if p1 > 0:
                m1.append(_dropout_mask((b, h1), p1, g, tdt))
            if p2 > 0:
                m2.append(_dropout_mask((b, h2), p2, g, tdt))
    if p1 > 0:
        h = h * torch.stack(m1)
    h = torch.relu(torch.bmm(h, W2) + b2[:, None, :])
    if p2 > 0:
        h = h * torch.stack(m2)
    return torch.bmm(h, W3)[:, :, 0] + b3


_PARAMS = ("W1", "b1", "W2", "b2", "W3", "b3")


def _targets(torch: Any, Yk: np.ndarray, attrs: Sequence[str], counts: dict[str, Any], tdt: Any) -> tuple[Any, Any, Any]:
    """(targets ``[A, n]``, known-label mask ``[A, n]``, positive weight ``n_neg / n_pos`` ``[A, 1]``) of the
    labels ``Yk`` ``[n, A]`` (1 positive, 0 negative, -1 unknown)."""
    y_t = torch.from_numpy((Yk == 1).astype(np.float32).T.copy()).to(tdt)  # [A, n]
    m_t = torch.from_numpy((Yk != -1).astype(np.float32).T.copy()).to(tdt)  # [A, n]
    n_pos = np.array([counts[a]["n_pos"] for a in attrs], dtype=np.float64)
    n_neg = np.array([counts[a]["n_neg"] for a in attrs], dtype=np.float64)
    pos_weight = torch.from_numpy((n_neg / n_pos).astype(np.float32))[:, None].to(tdt)  # [A, 1]
    return y_t, m_t, pos_weight


def _fit_batched(torch: Any, X_t: Any, targets: tuple[Any, Any, Any], params: list[Any], gens: Sequence[Any],
                 cfg: ProbeConfig, tdt: Any, progress: bool) -> None:
    """Train the stacked ``params`` in place: Adam with cosine annealing, minibatches in one seeded order, the
    masked, positive-weighted BCE summed over attributes (each attribute's loss the mean over its known labels)."""
    import torch.nn.functional as F

    y_t, m_t, pos_weight = targets
    n, n_a = int(X_t.shape[0]), len(gens)
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    g_data = torch.Generator().manual_seed(cfg.seed)
    bs = cfg.batch_size

    bar = _progress(cfg.epochs, progress, f"probe training ({n_a} attributes)")
    last = float("nan")
    for _epoch in range(cfg.epochs):
        perm = torch.randperm(n, generator=g_data)
        for start in range(0, n, bs):
            idx = perm[start : start + bs]
            z = _batched_logits(torch, X_t[idx], params, gens, cfg, tdt)  # [A, b]
            yb, mb = y_t[:, idx], m_t[:, idx]
            loss_el = F.binary_cross_entropy_with_logits(z, yb, pos_weight=pos_weight, reduction="none")
            loss = ((loss_el * mb).sum(dim=1) / mb.sum(dim=1).clamp(min=1.0)).sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            last = float(loss.detach()) / n_a
        sched.step()
        bar.set_postfix(loss=f"{last:.4f}")  # before update: a plain line printed by update shows it
        bar.update(1)
    bar.close()


def train_probes(
    X: np.ndarray,
    Y: np.ndarray,
    config: ProbeConfig | None = None,
    progress: bool = False,
    *,
    input_kind: str = "vis",
    encoders: dict[str, str] | None = None,
    extra: dict[str, Any] | None = None,
    dtype: str = "float32",
) -> ProbeSet:
    """Train one probe per eligible attribute, all in one batched model.

    Args:
        X: ``[n, d]`` float32 training inputs (one row per training object).
        Y: ``[n, 47]`` int8 labels in vocabulary order: 1 positive, 0 negative, -1 unknown (masked out of the loss).
        config: hyper-parameters (default: the paper's).
        progress: report progress over epochs (a bar on a terminal, plain lines in a log).
        input_kind: the input kind recorded in the manifest (``"vis"``, ``"vt"``, ``"t"``).
        encoders: encoder ids of the inputs, recorded in the manifest.
        extra: provenance recorded in the manifest.
        dtype: training precision; ``"float64"`` only to check exact agreement with :func:`train_probe_single`.

    Returns:
        A :class:`ProbeSet` over the attributes with >= ``config.min_positives`` known positives.
    """
    torch = _torch()

    cfg = config or ProbeConfig()
    tdt = _torch_dtype(dtype)
    X, Y = _check_xy(X, Y, N_ATTRIBUTES)
    attrs, counts, skipped = eligible_attributes(Y, cfg.min_positives)
    for a, why in skipped.items():
        logger.info("no probe for %s: %s", a, why)
    if not attrs:
        raise ValueError(
            f"No attribute has >= {cfg.min_positives} positive training objects; nothing to train "
            f"(lower min_positives or use more training scenes)."
        )
    cols = [ATTRIBUTES.index(a) for a in attrs]
    n, d = X.shape
    n_a = len(attrs)

    y_t, m_t, pos_weight = _targets(torch, Y[:, cols], attrs, counts, tdt)
    X_t = torch.from_numpy(X).to(tdt)

    gens, params = _batched_params(torch, cfg, attrs, d, tdt)
    t0 = time.perf_counter()
    _fit_batched(torch, X_t, (y_t, m_t, pos_weight), params, gens, cfg, tdt, progress)
    logger.info("trained %d probes on %d objects (d=%d) in %.1fs", n_a, n, d, time.perf_counter() - t0)

    out = {k: t.detach().numpy().astype(np.float32) for k, t in zip(_PARAMS, params, strict=True)}
    out["W1"] = np.ascontiguousarray(out["W1"].transpose(1, 0, 2))  # [A, d, h1]
    return ProbeSet(
        attributes=attrs,
        input_kind=input_kind,
        params=out,
        config=cfg,
        counts={a: counts[a] for a in attrs},
        skipped=skipped,
        encoders=dict(encoders or {}),
        data_hash=data_hash(X, Y),
        extra=dict(extra or {}),
    )


def _make_dropout_module(p: float, gen: torch.Generator) -> torch.nn.Module:
    _torch()
    from torch import nn

    class GeneratorDropout(nn.Module):
        """Inverted dropout whose masks come from ``gen`` (so both training paths draw the same masks)."""

        def __init__(self) -> None:
            super().__init__()
            self.p = p

        def forward(self, x: Any) -> Any:
            if not self.training or self.p == 0:
                return x
            return x * _dropout_mask(tuple(x.shape), self.p, gen, x.dtype)

    return GeneratorDropout()


def train_probe_single(
    X: np.ndarray,
    y: np.ndarray,
    attribute: str,
    config: ProbeConfig | None = None,
    progress: bool = False,
    *,
    input_kind: str = "vis",
    dtype: str = "float32",
) -> ProbeSet:
    """Reference implementation: train one attribute's probe alone with a plain ``nn.Sequential`` loop.

    Same seeds, batches, dropout masks, loss and optimiser as that attribute inside :func:`train_probes`.

    Args:
        X: ``[n, d]`` float32 inputs.
        y: ``[n]`` int8 labels of ``attribute`` (1/0/-1 unknown).
        attribute: the vocabulary attribute (fixes the seed stream).
    Returns:
        A one-attribute :class:`ProbeSet`.
    """
    torch = _torch()
    from torch import nn

    cfg = config or ProbeConfig()
    tdt = _torch_dtype(dtype)
    X, yy = _check_xy(X, y, None)
    if yy.ndim != 1:
        raise ValueError(f"y must be [n] labels of one attribute; got shape {yy.shape}.")
    elig, counts, skipped = eligible_attributes(yy[:, None], cfg.min_positives, [attribute])
    if not elig:
        raise ValueError(f"No probe for {attribute!r}: {skipped[attribute]}.")
    n, d = X.shape
    h1, h2 = cfg.hidden
    p1, p2 = cfg.dropout
    gen = torch.Generator().manual_seed(attribute_seed(cfg.seed, attribute))
    w1, b1, w2, b2, w3, b3 = _init_params(d, h1, h2, gen)
    lin1, lin2, lin3 = nn.Linear(d, h1), nn.Linear(h1, h2), nn.Linear(h2, 1)
    model = nn.Sequential(
        lin1, nn.ReLU(), _make_dropout_module(p1, gen), lin2, nn.ReLU(), _make_dropout_module(p2, gen), lin3
    )
    with torch.no_grad():
        for layer, (w, b) in zip((lin1, lin2, lin3), ((w1, b1), (w2, b2), (w3, b3)), strict=True):
            layer.weight.copy_(w.T)
            layer.bias.copy_(b)
    model.to(tdt)
    c = counts[attribute]
    loss_fn = nn.BCEWithLogitsLoss(
        pos_weight=torch.tensor([c["n_neg"] / c["n_pos"]], dtype=torch.float32).to(tdt), reduction="none"
    )
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    g_data = torch.Generator().manual_seed(cfg.seed)
    X_t = torch.from_numpy(X).to(tdt)
    y_t = torch.from_numpy((yy == 1).astype(np.float32)).to(tdt)
    m_t = torch.from_numpy((yy != -1).astype(np.float32)).to(tdt)
    model.train()
    bar = _progress(cfg.epochs, progress, f"probe {attribute}")
    for _epoch in range(cfg.epochs):
        perm = torch.randperm(n, generator=g_data)
        for start in range(0, n, cfg.batch_size):
            idx = perm[start : start + cfg.batch_size]
            z = model(X_t[idx])[:, 0]
            mb = m_t[idx]
            loss = (loss_fn(z, y_t[idx]) * mb).sum() / mb.sum().clamp(min=1.0)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        sched.step()
        bar.update(1)
    bar.close()
    params = {
        "W1": lin1.weight.detach().float().numpy().T[None],
        "b1": lin1.bias.detach().float().numpy()[None],
        "W2": lin2.weight.detach().float().numpy().T[None],
        "b2": lin2.bias.detach().float().numpy()[None],
        "W3": lin3.weight.detach().float().numpy().T[None],
        "b3": lin3.bias.detach().float().numpy()[None],
    }
    return ProbeSet(attributes=[attribute], input_kind=input_kind, params=params, config=cfg, counts={attribute: c})


def torch_predict(probes: ProbeSet, X: np.ndarray) -> np.ndarray:
    """Torch evaluation of ``probes`` (eval mode, no dropout): ``[n, A]`` sigmoid scores, to cross-check numpy."""
    torch = _torch()
    p = {k: torch.from_numpy(v) for k, v in probes.params.items()}
    with torch.no_grad():
        x = torch.from_numpy(np.ascontiguousarray(X, dtype=np.float32))
        h = torch.relu(torch.einsum("nd,adh->anh", x, p["W1"]) + p["b1"][:, None, :])
        h = torch.relu(torch.bmm(h, p["W2"]) + p["b2"][:, None, :])
        z = torch.bmm(h, p["W3"])[:, :, 0] + p["b3"]
        out: np.ndarray = torch.sigmoid(z).T.contiguous().numpy()
    return out

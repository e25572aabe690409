"""Supervised training of the plain MBRL model (paper Sec. 7 baselines, appendix "Hyperparameters").

Ordinary minibatch Adam (lr 0.001) on the mean squared error of normalised Δs over all
aggregated transitions, keeping the last epoch's parameters (the paper's fixed epoch count) or
the epoch with the lowest held-out loss (early stopping: a 3x500 network memorises its
training rollouts, its held-out loss rising while the training loss falls). Also the
per-epoch log record and callback type that the MAML trainer shares, so the CLI drives one
progress bar for both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.learning.functional import LossFn, Params, adam
from mole_cli.learning.model import DynamicsModel, as_loss_fn
from mole_cli.learning.transitions import Transitions

LR = 0.001  # Adam (paper appendix: 0.001)

#: Which epoch's parameters training returns: "last" (paper) or "best-val" (lowest held-out loss).
SELECTIONS = ("last", "best-val")


@dataclass(frozen=True)
class EpochLog:
    epoch: int  # 1-based
    epochs: int  # total planned
    train_loss: float  # mean training loss over the epoch (MAML: the adapted outer loss)
    val_loss: float | None = None  # loss on held-out data after the epoch (MAML: after adapting)
    pre_loss: float | None = None  # MAML only: the query loss before adapting
    val_pre: float | None = None  # MAML only: the validation query loss before adapting


EpochCallback = Callable[[EpochLog], None]


@dataclass(frozen=True)
class TrainResult:
    params: Params  # trained, detached
    history: list[EpochLog]
    inner_lr: dict[str, float | Tensor] | None = None  # a learned MAML inner step: per tensor or per unit
    selected_epoch: int | None = None  # 1-based epoch whose parameters ``params`` are (None: the last)


def train_supervised(model_or_loss: DynamicsModel | LossFn, params: Params, data: Transitions, epochs: int,
                     batch_size: int, generator: torch.Generator, lr: float = LR,
                     val: Transitions | None = None,
                     callback: EpochCallback | None = None, select: str = "last") -> TrainResult:
    """Minibatch Adam on the model loss; ``params`` is not modified.

    Each epoch is one pass over ``data`` in an order drawn from ``generator`` (a CPU generator);
    the last, smaller minibatch is kept. ``select="best-val"`` returns the parameters after the
    epoch with the lowest loss on ``val`` (ties: the earlier), or ``params`` themselves when no
    epoch improves on them. Shapes: data (N, ...), val (N_val, ...).
    """
    loss_fn = as_loss_fn(model_or_loss)
    n = len(data)
    if data.obs.dim() != 2 or n < 1:
        raise MoleError(f"supervised training needs a flat, non-empty batch of transitions; got obs "
                        f"of shape {tuple(data.obs.shape)}")
    if epochs < 0 or batch_size < 1:
        raise MoleError(f"need epochs >= 0 and batch_size >= 1; got {epochs}, {batch_size}")
    if select not in SELECTIONS:
        raise MoleError(f"unknown epoch selection {select!r}; valid choices: {', '.join(SELECTIONS)}")
    if select == "best-val" and (val is None or len(val) == 0):
        raise MoleError("epoch selection best-val needs held-out transitions")
    theta = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
    device = next(iter(theta.values())).device
    data = data.to(device)
    val = None if val is None else val.to(device)
    optimizer = adam(list(theta.values()), lr)
    history: list[EpochLog] = []
    best: tuple[float, int, Params] | None = None  # (val loss, epoch, params) for best-val
    if select == "best-val":
        with torch.no_grad():
            best = (float(loss_fn(theta, val)), 0, {k: v.detach().clone() for k, v in theta.items()})
    for epoch in range(epochs):
        order = torch.randperm(n, generator=generator).to(device)
        total = torch.zeros((), device=device)
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            batch = Transitions(data.obs[idx], data.action[idx], data.next_obs[idx])
            loss = loss_fn(theta, batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += loss.detach() * idx.numel()  # weight by size: the epoch mean is per transition
        val_loss = None
        if val is not None:
            with torch.no_grad():
                val_loss = float(loss_fn(theta, val))
        log = EpochLog(epoch + 1, epochs, float(total) / n, val_loss)
        history.append(log)
        if best is not None and val_loss < best[0]:
            best = (val_loss, epoch + 1, {k: v.detach().clone() for k, v in theta.items()})
        if callback is not None:
            callback(log)
    if best is not None:
        return TrainResult(best[2], history, selected_epoch=best[1])
    return TrainResult({k: v.detach() for k, v in theta.items()}, history)

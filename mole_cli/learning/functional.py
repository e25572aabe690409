"""Functional vocabulary shared by MAML, the online mixture and the methods.

Parameters are an explicit ``dict[str, Tensor]`` so that ``torch.func`` can differentiate,
adapt and vectorise them. A ``LossFn`` maps (params, batch) to a scalar mean loss.
"""

from __future__ import annotations

import math
from typing import Callable

import torch
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.learning.transitions import Transitions

Params = dict[str, Tensor]
LossFn = Callable[[Params, Transitions], Tensor]
#: A step size: one number for every tensor, or one per parameter tensor (a learned per-layer step).
StepSize = float | Tensor | dict[str, float | Tensor]


#: η, the inner SGD step (paper appendix: 0.01): MAML's inner step and every online step's default.
INNER_LR = 0.01


def step_for(lr: StepSize, name: str) -> float | Tensor:
    """The step size that applies to parameter tensor ``name``: one number, or a tensor of its
    shape for a per-unit step, whose weight matrices are held factored (``unit_step``)."""
    if not isinstance(lr, dict):
        return lr
    if name in lr:
        return lr[name]
    return torch.outer(lr[name + OUT_UNITS], lr[name + IN_UNITS])


#: A per-unit step of weight matrix ``W`` is held as two vectors, ``W:out`` (a, one per output unit)
#: and ``W:in`` (b, one per input): η_jk = a_j b_k (factored Meta-SGD). The low-rank MAML path
#: then stays low-rank: ((h ⊙ b) Hᵀ)(D ⊙ a) is the adapted layer's correction.
OUT_UNITS, IN_UNITS = ":out", ":in"


def unit_step(lr: StepSize, name: str) -> tuple[Tensor, Tensor] | None:
    """(a, b), the factors of weight ``name``'s per-unit step; None when its step is not per unit."""
    if isinstance(lr, dict) and name not in lr and name + OUT_UNITS in lr:
        return lr[name + OUT_UNITS], lr[name + IN_UNITS]
    return None


#: Online steps clip the gradient's global L2 norm to this (None or 0: never, the paper's plain step).
MAX_GRAD_NORM: float | None = None


#: Devices whose torch Adam has the fused kernel (one pass over every tensor a step).
_FUSED_ADAM_DEVICES = ("cpu", "cuda")


def adam(tensors: list[Tensor], lr: float) -> torch.optim.Adam:
    """Adam over ``tensors`` (updated in place), fused where the device has the kernel: one pass
    over all tensors instead of a dozen ops per tensor, ~1 ms less a step for the paper's 3x500
    network on a CPU (4% of a MAML meta-step, 7% of a plain minibatch step), the same update up to
    float rounding."""
    fused = bool(tensors) and all(t.device.type in _FUSED_ADAM_DEVICES and t.dtype.is_floating_point for t in tensors)
    return torch.optim.Adam(tensors, lr=lr, fused=fused or None)


def check_max_norm(value: float | None, name: str = "max_grad_norm") -> None:
    """``None`` or 0 (no clipping) or a finite number > 0; else a one-line MoleError naming ``name``."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise MoleError(f"{name} must be a finite number > 0, or 0 for no clipping, got {value}")


def clip_grads(grads: Params, max_norm: float | None) -> Params:
    """``grads`` scaled down so that their global L2 norm (over every tensor) is at most ``max_norm``.

    A step's size then stays bounded on the rare windows (a contact, a fall) whose gradient is
    tens of times the usual one, while an ordinary step is unchanged. ``None`` or 0: ``grads`` as given.
    """
    if not max_norm:
        return grads
    norm = torch.sqrt(sum((g.detach().to(torch.float64) ** 2).sum() for g in grads.values()))
    scale = float(max_norm / norm) if float(norm) > max_norm else 1.0
    return grads if scale == 1.0 else {n: g * scale for n, g in grads.items()}


def value_and_grads(loss_fn: LossFn, params: Params, batch: Transitions) -> tuple[Tensor, Params]:
    """L(θ, batch) and ∇θ L(θ, batch), both detached."""
    names = list(params)
    leaves = [params[n].detach().requires_grad_(True) for n in names]
    with torch.enable_grad():
        loss = loss_fn(dict(zip(names, leaves)), batch)
        grads = torch.autograd.grad(loss, leaves)
    return loss.detach(), dict(zip(names, grads))


def sgd_step(loss_fn: LossFn, params: Params, batch: Transitions, lr: StepSize,
             create_graph: bool = False, max_norm: float | None = None) -> Params:
    """One SGD step ``θ − lr · ∇θ L(θ, batch)`` (paper Sec. 5, the inner update / Eq. m-step);
    ``lr`` is one number or one per parameter tensor; ``max_norm`` clips the gradient first
    (``clip_grads``).

    ``create_graph=True`` keeps the graph so an outer loss can differentiate through the step
    (second-order MAML); otherwise the returned tensors are detached leaves of no graph.
    """
    names = list(params)
    values = [params[n] for n in names]
    if not create_graph:
        values = [v.detach().requires_grad_(True) for v in values]
    with torch.enable_grad():
        loss = loss_fn(dict(zip(names, values)), batch)
        grads = torch.autograd.grad(loss, values, create_graph=create_graph)
    grads = clip_grads(dict(zip(names, grads)), max_norm)
    out = {n: v - step_for(lr, n) * grads[n] for n, v in zip(names, values)}
    if not create_graph:
        out = {n: v.detach() for n, v in out.items()}
    return out


def clone_params(params: Params) -> Params:
    return {k: v.detach().clone() for k, v in params.items()}


def params_finite(params: Params) -> bool:
    return all(bool(torch.isfinite(v).all()) for v in params.values())


def update_usable(loss_fn: LossFn, params: Params, batch: Transitions) -> bool:
    """True when ``params`` give a finite loss on ``batch``.

    One check covers both faults of a too-large step: non-finite weights always make the loss
    non-finite (IEEE: 0·NaN = NaN, so even a dead ReLU unit passes it on), and huge-but-finite
    weights that predict inf or NaN do too — a pass over every weight would catch only the first.
    """
    with torch.no_grad():
        return bool(torch.isfinite(loss_fn(params, batch)))

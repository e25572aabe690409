"""The optimiser of online steps that carry parameters forward (continued adaptation, the plain
model's online steps, MOLe's M step): plain SGD, the paper's, or Adam.

A setting is a string: ``sgd`` (step ``θ − lr·g`` with the method's own step size) or ``adam``
/ ``adam:LR`` (Adam with learning rate LR, default ``ADAM_LR``). Adam's state (the moment
estimates and its step count) belongs to one parameter set and lives as long as it does; a
method keeps it next to the parameters it updates, and a rolled-back update keeps the old state
too. The functions are pure: they return new parameters and a new state.

Why both: an SGD step is as large as the gradient, which is small on the window of a robot that
barely moves, so SGD learns slowly when the model is most wrong about what would make it move;
Adam's per-weight normalisation sets the step's size by its rate instead. The same normalisation
moves every weight by about that rate when the model is already right, so on tasks the prior
knows Adam drifts where SGD stays put (measured: docs/results/adaptation.md). The
meta-trained step from θ* (k-shot, MOLe's new-task proposal) stays SGD: it is the step MAML
trained the prior for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from mole_cli.errors import MoleError
from mole_cli.learning.functional import Params, StepSize, step_for

OPTIMIZERS = ("sgd", "adam")
#: The paper's anchor: carried-forward steps start from where the last one ended.
PAPER_ANCHOR = 0.0
#: The paper's online optimiser: one plain SGD step.
PAPER_OPTIMIZER = "sgd"
#: Adam's learning rate when ``adam`` names none: the rate the models are trained at offline.
ADAM_LR = 1e-3
ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8


@dataclass(frozen=True)
class OnlineOptimizer:
    """A parsed optimiser setting: ``kind`` in ``OPTIMIZERS``; ``lr`` is Adam's (unused by SGD)."""

    kind: str = PAPER_OPTIMIZER
    lr: float = ADAM_LR

    @property
    def stateful(self) -> bool:
        return self.kind == "adam"


@dataclass(frozen=True)
class AdamState:
    """Adam's first and second moment estimates per tensor, and the steps taken."""

    m: Params
    v: Params
    t: int = 0


def parse_optimizer(text: str) -> OnlineOptimizer:
    """``sgd``, ``adam`` or ``adam:LR`` -> OnlineOptimizer; anything else a one-line MoleError."""
    kind, sep, raw = str(text).strip().lower().partition(":")
    if kind not in OPTIMIZERS or (sep and kind != "adam"):
        raise MoleError(f"unknown online optimiser {text!r}; valid choices: sgd, adam, adam:LR (e.g. adam:0.001)")
    if not sep:
        return OnlineOptimizer(kind)
    try:
        lr = float(raw)
    except ValueError:
        lr = math.nan
    if not (math.isfinite(lr) and lr > 0):
        raise MoleError(f"Adam's learning rate in {text!r} must be a finite number > 0")
    return OnlineOptimizer(kind, lr)


def init_state(opt: OnlineOptimizer, params: Params) -> AdamState | None:
    """A fresh state for ``params`` (None for SGD, which has none)."""
    if not opt.stateful:
        return None
    zeros = {n: torch.zeros_like(v.detach()) for n, v in params.items()}
    return AdamState(zeros, {n: z.clone() for n, z in zeros.items()}, 0)


def apply_step(opt: OnlineOptimizer, params: Params, grads: Params, state: AdamState | None,
               sgd_lr: StepSize, weight: float = 1.0) -> tuple[Params, AdamState | None]:
    """One step of ``opt`` on ``params`` given their ``grads``, scaled by ``weight`` (MOLe: the
    component's posterior). SGD: ``θ − weight·sgd_lr·g``. Adam: the moments take the unweighted
    gradient and the step is ``weight·lr·m̂/(√v̂ + ε)``, so a component's posterior scales its
    step, as in the paper's M step, without its (normalised-away) effect on the gradient."""
    if not opt.stateful:
        return {n: v - weight * step_for(sgd_lr, n) * grads[n] for n, v in params.items()}, None
    if state is None:
        state = init_state(opt, params)
    b1, b2 = ADAM_BETAS
    t = state.t + 1
    m = {n: b1 * state.m[n] + (1 - b1) * g for n, g in grads.items()}
    v = {n: b2 * state.v[n] + (1 - b2) * g * g for n, g in grads.items()}
    c1, c2 = 1 - b1 ** t, 1 - b2 ** t
    new = {n: p - weight * opt.lr * (m[n] / c1) / (torch.sqrt(v[n] / c2) + ADAM_EPS) for n, p in params.items()}
    return new, AdamState(m, v, t)


def check_anchor(value: float, name: str = "online anchor") -> None:
    """An anchor is a fraction in [0, 1]; anything else is a one-line MoleError."""
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise MoleError(f"{name} must be a number in [0, 1] (0: the paper's, 1: from the start every step), got {value}")


def pull_back(params: Params, start: Params, rate: float) -> Params:
    """``start + (1 − rate)·(params − start)``: parameters a fraction ``rate`` of the way back to
    ``start``, where an anchored online step begins. Rate 0 is the paper's carried-forward step
    (the parameters themselves); rate 1 steps from ``start`` every time, as k-shot does from θ*.

    Why: the prior is meta-trained for one step from θ*; many steps carried forward drift to
    parameters it was never trained to adapt from, and on a task the prior knows that drift
    loses return (docs/results/adaptation.md, "anchored online steps")."""
    if rate <= 0.0:
        return params
    return {n: start[n] + (1.0 - rate) * (v - start[n]) for n, v in params.items()}

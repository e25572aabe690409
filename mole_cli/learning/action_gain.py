"""Actuator gains: which parameters an online learner adapts (the network, per-action gains, or both).

The gain-augmented model is f_θ,g(s, a) = f_θ(s, g ⊙ a): a multiplier g_j on each commanded action
before the network sees it. g = 1 is the network as trained; a reversed motor is g_j = −1, a
weakened one 0 < g_j < 1, a dead one g_j = 0 — every fault of the motor-malfunction and
crippled-leg tasks — so an online learner adapting g (A numbers) can represent them exactly, where
one adapting the network's weights must find the same change among a million directions from a
window of closed-loop data that rarely identifies it.

g folds exactly into the first layer, so the planner only ever sees plain network parameters.
With the inputs z-scored, x_a = (g ⊙ a − μ_a) / σ_a, the first layer's action part is

    W_a x_a = (W_a diag g) (a − μ_a) / σ_a + W_a ((g − 1) ⊙ μ_a / σ_a).

``network`` is the paper's (every method adapts θ); ``gains`` keeps θ at the model's weights and
adapts g; ``both`` adapts θ with its step and g with its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal, get_args

import torch
from torch import Tensor

from mole_cli.errors import unknown_choice
from mole_cli.learning.functional import LossFn, Params, StepSize, step_for
from mole_cli.learning.model import DynamicsModel

Adapt = Literal["network", "gains", "both"]
ADAPT: tuple[str, ...] = get_args(Adapt)
#: What the paper's online learners adapt: every weight of the network.
PAPER_ADAPT: Adapt = "network"
#: Parameter name of the gains in an adapted parameter dict.
GAIN = "action_gain"
#: Step size of the gains' online SGD step. Measured on a sign-negative trial's closed-loop data
#: with the shipped motor-malfunction prior (continued, one step per time step): g reached −1 on
#: every actuator within 50 steps and the model then ranked random action sequences as well as
#: the prior ranks them on the normal task (Spearman 0.79-0.80; 0.1: 300 steps, still 0.74).
GAIN_LR = 1.0


def fold(network: Params, gain: Tensor, model: DynamicsModel) -> Params:
    """Plain network parameters equal to ``network`` fed the actions ``gain ⊙ a``.

    Works on batched (vmapped) gains. Shapes: gain (A,).
    """
    a = model.config.action_dim
    w = network["l0.weight"]
    mean, std = model.normaliser.in_mean[-a:], model.normaliser.in_std[-a:]
    out = dict(network)
    out["l0.weight"] = torch.cat([w[:, :-a], w[:, -a:] * gain], dim=-1)
    out["l0.bias"] = network["l0.bias"] + (w[:, -a:] * ((gain - 1.0) * mean / std)).sum(-1)
    return out


@dataclass(frozen=True)
class Adaptation:
    """What an online method adapts: its initial parameters, their loss, their step sizes, and the
    network the planner uses for a set of them."""

    init: Params
    loss_fn: LossFn
    step: StepSize
    to_network: Callable[[Params], Params]


def check_adapt(adapt: str) -> Adapt:
    if adapt not in ADAPT:
        raise unknown_choice("adapt", adapt, list(ADAPT))
    return adapt  # type: ignore[return-value]


def adaptation(model: DynamicsModel, params: Params, adapt: str, network_step: StepSize,
               gain_step: float = GAIN_LR) -> Adaptation:
    """The parameters, loss and steps of an online learner that adapts ``adapt`` of ``params``."""
    adapt = check_adapt(adapt)
    if adapt == "network":
        return Adaptation(params, model.loss, network_step, lambda p: p)
    ones = torch.ones(model.config.action_dim, device=params["l0.weight"].device)
    if adapt == "gains":
        frozen = {k: v.detach() for k, v in params.items()}
        return Adaptation({GAIN: ones}, lambda p, batch: model.loss(fold(frozen, p[GAIN], model), batch),
                          gain_step, lambda p: fold(frozen, p[GAIN], model))

    def split(p: Params) -> Params:
        return fold({k: v for k, v in p.items() if k != GAIN}, p[GAIN], model)

    steps = {k: step_for(network_step, k) for k in params}
    return Adaptation({**params, GAIN: ones}, lambda p, batch: model.loss(split(p), batch),
                      {**steps, GAIN: gain_step}, split)

"""The five online methods compared in the paper (Sec. 7, methods (a)-(d) and MOLe).

- ``mole``: the online mixture (``mixture.OnlineMixture``) starting from the meta-trained prior θ*.
- ``kshot``: θ* adapted one step on the newest K every step, never carried forward (GrBAL).
- ``continued``: θ* adapted, then every step one SGD step from the previous step's parameters.
- ``mbrl``: the plain supervised model, fixed.
- ``mbrl-online``: the plain model with one online SGD step per time step (dynamic evaluation).

Every method sees the same two windows per step (newest K, older K) and answers which
parameters to plan with. Methods without a mixture report probs = [1.0], active 0, 1 component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Literal, Protocol

import torch
from torch import Tensor

from mole_cli.errors import MoleError, unknown_choice
from mole_cli.learning import functional as fn
from mole_cli.learning.online_optimizer import (
    PAPER_ANCHOR,
    PAPER_OPTIMIZER,
    apply_step,
    check_anchor,
    init_state,
    parse_optimizer,
    pull_back,
)
from mole_cli.learning.transitions import Transitions
from mole_cli.online.mixture import MixtureConfig, OnlineMixture

ModelKind = Literal["prior", "plain"]

#: Online step of a plain model (``mbrl-online``), which was never trained for a step size (paper: 0.01).
PLAIN_ONLINE_LR = fn.INNER_LR


@dataclass(frozen=True)
class MethodConfig:
    """Run-time settings of the online methods (paper Table "run-time")."""

    mixture: MixtureConfig = field(default_factory=MixtureConfig)  # MOLe's mixture settings
    adapt_lr: fn.StepSize = fn.INNER_LR  # step size of kshot, continued and mbrl-online (paper: 0.01); or one per tensor
    online_steps: int = 1  # SGD steps per time step of k-shot, continued and mbrl-online (paper: 1)
    max_grad_norm: float | None = fn.MAX_GRAD_NORM  # clip each online step's gradient norm (paper: None, never)
    optimizer: str = PAPER_OPTIMIZER  # of continued and mbrl-online: sgd (paper, step adapt_lr) or adam[:LR] (online_optimizer.py)
    anchor: float = PAPER_ANCHOR  # continued and mbrl-online start each step this fraction of the way back to their first parameters (paper: 0)

    def __post_init__(self) -> None:
        sizes = self.adapt_lr.values() if isinstance(self.adapt_lr, dict) else [self.adapt_lr]
        if not all(math.isfinite(float(v)) and float(v) >= 0 for v in sizes):  # 0: never adapt
            raise MoleError(f"online step size must be a finite number >= 0, got {self.adapt_lr}")
        if self.online_steps < 1:
            raise MoleError(f"online steps per time step must be >= 1, got {self.online_steps}")
        fn.check_max_norm(self.max_grad_norm)
        parse_optimizer(self.optimizer)
        check_anchor(self.anchor)


@dataclass(frozen=True)
class MethodStep:
    """One step's report. Shapes: probs (n_components,), sums to 1."""

    probs: Tensor
    active: int
    created: bool
    n_components: int
    events: list[str] = field(default_factory=list)


class OnlineMethod(Protocol):
    name: str

    def observe(self, newest: Transitions, older: Transitions) -> MethodStep: ...

    def params_for_planning(self) -> fn.Params: ...


def _single(events: list[str] | None = None) -> MethodStep:
    return MethodStep(torch.ones(1, dtype=torch.float64), 0, False, 1, events or [])


class MoleMethod:
    """MOLe: EM over a CRP mixture of components adapted from θ*."""

    name = "mole"

    def __init__(self, loss_fn: fn.LossFn, params: fn.Params, config: MethodConfig = MethodConfig(),
                 n_values_per_transition: int | None = None) -> None:
        self.mixture = OnlineMixture(loss_fn, params, config.mixture, n_values_per_transition)

    def observe(self, newest: Transitions, older: Transitions) -> MethodStep:
        s = self.mixture.step(newest, older)
        return MethodStep(s.probs, s.active, s.created, s.n_components, s.events)

    def params_for_planning(self) -> fn.Params:
        return self.mixture.params_for_planning()


class KShot:
    """GrBAL's k-shot adaptation: every step θ = θ* − η ∇loss(θ*, newest), from the prior each time;
    with ``online_steps`` N > 1, N such steps in a row (each from the last), still from θ*."""

    name = "kshot"

    def __init__(self, loss_fn: fn.LossFn, params: fn.Params, config: MethodConfig = MethodConfig(),
                 n_values_per_transition: int | None = None) -> None:
        self.loss_fn, self.lr, self.max_norm = loss_fn, config.adapt_lr, config.max_grad_norm
        self.n_steps = config.online_steps
        self.prior = fn.clone_params(params)
        self.current = self.prior

    def observe(self, newest: Transitions, older: Transitions) -> MethodStep:
        adapted = self.prior
        for _ in range(self.n_steps):
            adapted = fn.sgd_step(self.loss_fn, adapted, newest, self.lr, max_norm=self.max_norm)
        if not fn.update_usable(self.loss_fn, adapted, newest):
            self.current = self.prior
            return _single(["k-shot adaptation non-finite; planning with the prior"])
        self.current = adapted
        return _single()

    def params_for_planning(self) -> fn.Params:
        return self.current


class Continued:
    """``online_steps`` steps per time step from the previous step's parameters (``continued``,
    ``mbrl-online``; the paper takes one SGD step); with ``optimizer`` adam, Adam steps whose
    state lives as long as the parameters; with ``anchor`` ρ, from the previous step's parameters
    pulled a fraction ρ back to the first ones (ρ = 1 with SGD is k-shot from them)."""

    def __init__(self, loss_fn: fn.LossFn, params: fn.Params, config: MethodConfig = MethodConfig(),
                 n_values_per_transition: int | None = None, name: str = "continued") -> None:
        self.name = name
        self.loss_fn, self.lr, self.n_steps = loss_fn, config.adapt_lr, config.online_steps
        self.max_norm = config.max_grad_norm
        self.current = fn.clone_params(params)
        self.start, self.anchor = self.current, config.anchor
        self.optimizer = parse_optimizer(config.optimizer)
        self.state = init_state(self.optimizer, self.current)

    def observe(self, newest: Transitions, older: Transitions) -> MethodStep:
        updated, state = pull_back(self.current, self.start, self.anchor), self.state
        for _ in range(self.n_steps):
            grads = fn.clip_grads(fn.value_and_grads(self.loss_fn, updated, newest)[1], self.max_norm)
            updated, state = apply_step(self.optimizer, updated, grads, state, self.lr)
        if not fn.update_usable(self.loss_fn, updated, newest):
            return _single([f"{self.name} update non-finite; rolled back"])
        self.current, self.state = updated, state
        return _single()

    def params_for_planning(self) -> fn.Params:
        return self.current


class Fixed:
    """The plain model, never updated (``mbrl``)."""

    name = "mbrl"

    def __init__(self, loss_fn: fn.LossFn, params: fn.Params, config: MethodConfig = MethodConfig(),
                 n_values_per_transition: int | None = None) -> None:
        self.current = fn.clone_params(params)

    def observe(self, newest: Transitions, older: Transitions) -> MethodStep:
        return _single()

    def params_for_planning(self) -> fn.Params:
        return self.current


class OnNetwork:
    """A method adapting other parameters than the network's (e.g. actuator gains,
    ``learning.action_gain``), planning with the network they define."""

    def __init__(self, inner: OnlineMethod, to_network: Callable[[fn.Params], fn.Params]) -> None:
        self.inner, self.to_network = inner, to_network
        self.name = inner.name

    def observe(self, newest: Transitions, older: Transitions) -> MethodStep:
        return self.inner.observe(newest, older)

    def params_for_planning(self) -> fn.Params:
        return self.to_network(self.inner.params_for_planning())


MethodFactory = Callable[..., OnlineMethod]

#: name -> constructor(loss_fn, params, config, n_values_per_transition=None).
METHODS: dict[str, MethodFactory] = {
    "mole": MoleMethod,
    "kshot": KShot,
    "continued": Continued,
    "mbrl": Fixed,
    "mbrl-online": lambda loss_fn, params, config=MethodConfig(), n_values_per_transition=None: Continued(
        loss_fn, params, config, n_values_per_transition, name="mbrl-online"
    ),
}

#: Which trained model each method starts from: the MAML prior θ* or the plain MBRL model.
METHOD_MODEL: dict[str, ModelKind] = {
    "mole": "prior",
    "kshot": "prior",
    "continued": "prior",
    "mbrl": "plain",
    "mbrl-online": "plain",
}


_STEPPING = frozenset({"adapt_lr", "online_steps", "max_grad_norm"})
#: The online settings each method's steps use (``MethodConfig``'s names; MOLe's reach it through
#: its mixture, ``planning.agent.make_agent``); a trial refuses options for the others.
METHOD_SETTINGS: dict[str, frozenset[str]] = {
    "mole": frozenset({"mixture", "adapt_lr", "max_grad_norm", "optimizer", "anchor"}),
    "kshot": _STEPPING,
    "continued": _STEPPING | {"optimizer", "anchor"},
    "mbrl": frozenset(),
    "mbrl-online": _STEPPING | {"optimizer", "anchor"},
}


def model_kind(name: str) -> ModelKind:
    """"prior" or "plain": the model a method needs. Unknown names raise MoleError."""
    if name not in METHOD_MODEL:
        raise unknown_choice("method", name, list(METHOD_MODEL))
    return METHOD_MODEL[name]


def make_method(name: str, loss_fn: fn.LossFn, params: fn.Params, config: MethodConfig = MethodConfig(),
                n_values_per_transition: int | None = None) -> OnlineMethod:
    """Build a registered method by name. Unknown names raise MoleError listing the valid ones."""
    if name not in METHODS:
        raise unknown_choice("method", name, list(METHODS))
    return METHODS[name](loss_fn, params, config, n_values_per_transition)

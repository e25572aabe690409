"""The MPC agent: recent-transition history, one online method, and the random-shooting planner.

Per control step (paper Sec. 6 (1)-(4)): the newest K transitions x_t update the method (for
MOLe: E step, M step, new-task proposal, Algorithm 1), a separate window of the K transitions
before them feeds the new-task proposal, and the planner picks the next action with the
parameters the method selects. Works on tensors and callables only: no simulator inside.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from torch import Tensor

from mole_cli.learning.action_gain import GAIN_LR, PAPER_ADAPT, adaptation
from mole_cli.learning.functional import INNER_LR, MAX_GRAD_NORM, Params, StepSize
from mole_cli.learning.model import DynamicsModel
from mole_cli.learning.online_optimizer import PAPER_ANCHOR, PAPER_OPTIMIZER
from mole_cli.learning.transitions import Transitions
from mole_cli.online.methods import MethodStep, OnlineMethod
from mole_cli.planning.forward import PlanningForward
from mole_cli.planning.planner import PlannerConfig, make_planner

Reward3 = Callable[[Tensor, Tensor, Tensor], Tensor]


@dataclass
class AgentStep:
    action: np.ndarray
    predicted_return: float
    plan_ms: float
    update_ms: float
    pred_mse: float  # loss of the planning parameters on the newest window, before this update
    method: MethodStep | None = None
    events: list[str] = field(default_factory=list)


class History:
    """A ring of the most recent transitions, kept as preallocated tensors.

    Shapes: obs/next_obs (capacity, S), action (capacity, A).
    """

    def __init__(self, obs_dim: int, action_dim: int, capacity: int, device: torch.device | str = "cpu") -> None:
        self.capacity = capacity
        self.obs = torch.zeros(capacity, obs_dim, device=device)
        self.action = torch.zeros(capacity, action_dim, device=device)
        self.next_obs = torch.zeros(capacity, obs_dim, device=device)
        self.count = 0

    def add(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> None:
        # Shift left by one: capacity is 2K (tiny), so a copy is cheaper than ring indexing logic.
        for buf, value in ((self.obs, obs), (self.action, action), (self.next_obs, next_obs)):
            buf[:-1] = buf[1:].clone()
            buf[-1] = torch.as_tensor(value, dtype=buf.dtype)
        self.count += 1

    def last(self, n: int, skip: int = 0) -> Transitions:
        """The ``n`` transitions ending ``skip`` steps before the newest."""
        end = self.capacity - skip
        return Transitions(self.obs[end - n:end], self.action[end - n:end], self.next_obs[end - n:end])


class Agent:
    """Online method + planner. ``observe`` after every transition, ``act`` before every step."""

    def __init__(self, model: DynamicsModel, method: OnlineMethod, planner, k: int) -> None:
        self.model = model
        self.method = method
        self.planner = planner
        self.forward = PlanningForward(model)  # its buffers live as long as the agent
        self.k = k
        cfg = model.config
        self.history = History(cfg.obs_dim, cfg.action_dim, 2 * k, model.device)
        self._pending: MethodStep | None = None
        self._pending_mse = float("nan")
        self._pending_ms = 0.0

    @property
    def last_update(self) -> MethodStep | None:
        """What the method's update after the last observed transition did (None before K are known
        and once ``act`` has reported it)."""
        return self._pending

    def observe(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> None:
        """Record a transition and, once K are known, run the method's online update."""
        self.history.add(obs, action, next_obs)
        if self.history.count < self.k:
            return
        newest = self.history.last(self.k)
        # The proposal's separate window: the K before the newest; empty (no proposal) until 2K
        # transitions are known, so a proposal is never scored on the data it was adapted on.
        older = self.history.last(self.k, skip=self.k) if self.history.count >= 2 * self.k else newest[0:0]
        t0 = time.perf_counter()
        with torch.no_grad():
            self._pending_mse = float(self.model.loss(self.method.params_for_planning(), newest))
        self._pending = self.method.observe(newest, older)
        self._pending_ms = (time.perf_counter() - t0) * 1e3

    def act(self, obs: np.ndarray, reward: Reward3) -> AgentStep:
        full: Params = self.method.params_for_planning()
        config = self.planner.config
        precision = config.precision
        t0 = time.perf_counter()
        result = self.planner.plan(self.forward.bind(full, precision), reward,
                                   torch.as_tensor(obs, dtype=torch.float32, device=self.model.device),
                                   predict_fp32=self.forward.bind(full, "fp32") if config.rescores else None)
        plan_ms = (time.perf_counter() - t0) * 1e3
        step = AgentStep(
            action=result.action.detach().cpu().numpy().astype(np.float64),
            predicted_return=float(result.predicted_return),
            plan_ms=plan_ms,
            update_ms=self._pending_ms,
            pred_mse=self._pending_mse,
            method=self._pending,
            events=(list(self._pending.events) if self._pending is not None else [])
            + (["planner: every candidate's predicted return is non-finite; acting on an arbitrary one"]
               if result.diverged else []),
        )
        self._pending, self._pending_ms, self._pending_mse = None, 0.0, float("nan")
        return step


def make_agent(model: DynamicsModel, params: Params, method: str, action_low, action_high, *, seed: int,
               k: int = 16, lr: StepSize = INNER_LR, planner: PlannerConfig = PlannerConfig(),
               mixture: dict | None = None, online_steps: int = 1, adapt: str = PAPER_ADAPT,
               gain_lr: float = GAIN_LR, device: str = "cpu", family=None,
               max_grad_norm: float | None = MAX_GRAD_NORM, online_optimizer: str = PAPER_OPTIMIZER,
               online_anchor: float = PAPER_ANCHOR) -> Agent:
    """An agent running ``method`` from ``params`` with a seeded planner; ``adapt`` says which
    parameters its online steps change (``learning.action_gain``); ``family`` is the task's gait
    family, which planner ``gait`` searches; ``max_grad_norm`` clips every online step's gradient
    (MOLe's M step and proposal too, unless ``mixture`` sets its own); ``online_optimizer`` is the
    optimiser of the steps that carry parameters forward (continued, mbrl-online, MOLe's M step) and
    ``online_anchor`` how far back to their first parameters each of them starts."""
    from mole_cli.online.methods import MethodConfig, OnNetwork, make_method
    from mole_cli.online.mixture import MixtureConfig

    model = model.to(device)
    params = {n: v.to(device) for n, v in params.items()}
    adapted = adaptation(model, params, adapt, lr, gain_lr)
    step = adapted.step
    mix = {"lr": step, "proposal_lr": step, "max_grad_norm": max_grad_norm, "optimizer": online_optimizer,
           "anchor": online_anchor, **(mixture or {})}
    cfg = MethodConfig(mixture=MixtureConfig(**mix), adapt_lr=step, online_steps=online_steps,
                       max_grad_norm=max_grad_norm, optimizer=online_optimizer, anchor=online_anchor)
    online = make_method(method, adapted.loss_fn, adapted.init, cfg, n_values_per_transition=model.config.obs_dim)
    if adapt != PAPER_ADAPT:
        online = OnNetwork(online, adapted.to_network)
    return Agent(model, online, make_planner(planner, action_low, action_high, device=device, seed=seed, family=family), k)

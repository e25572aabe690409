"""MPC over a low-dimensional family of action sequences: a parametrised gait.

A candidate is not H x A raw actions but a parameter vector p of an :class:`ActionFamily` (for
the crawler: an alternating-tripod gait's period, swing, lift and turn), which the family turns
into the H actions that continue the gait from its current phase. CEM searches p: the first
iteration draws uniformly from the family's box, with the previous step's choice as its first
candidate; later iterations sample around the elites. After each plan the phase advances by the
chosen candidate's phase step, so the executed actions form one continuous gait whose parameters
may change at every control step.

Why: at 100 Hz, a tenth of a second of raw 12-D actions barely moves a legged robot, a learned
model ranks such sequences poorly, and CEM over them finds the sequences the model overrates.
Every member of a gait family walks, so the search chooses among ways of walking, and at the same
model budget (candidates x iterations x horizon) the horizon can cover a gait cycle.

The planner knows nothing of the robot: the family is any object with the protocol's members.
"""

from __future__ import annotations

import math
from typing import Protocol

import torch
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.planning.planner import (
    PLANNER_CLASSES,
    EvaluateFn,
    Planner,
    PlannerConfig,
)


class ActionFamily(Protocol):
    """Action sequences indexed by a few parameters and a phase (radians)."""

    #: One name per parameter.
    names: tuple[str, ...]
    #: The parameters' box. Shapes: (P,).
    low: Tensor
    high: Tensor

    def sequences(self, params: Tensor, phase: float, horizon: int) -> Tensor:
        """The ``horizon`` actions each parameter vector gives from ``phase`` on.

        Shapes: params (N, P) -> (H, N, A), inside the action box.
        """
        ...

    def phase_step(self, params: Tensor) -> float:
        """How far one control step advances the phase under ``params`` (P,), in radians."""
        ...


def check_planner_family(kind: str, family: ActionFamily | None) -> None:
    """A one-line error if planner ``kind`` searches a gait family and the task has none."""
    if kind == "gait" and family is None:
        raise MoleError("planner gait needs a task with a gait family (env crawler); this task has none; "
                        "valid planners for it: rs, cem, mppi")


class GaitPlanner(Planner):
    """CEM over an :class:`ActionFamily`'s parameters; the phase is carried between plans."""

    def __init__(self, config: PlannerConfig, action_low: Tensor, action_high: Tensor,
                 family: ActionFamily | None, device: torch.device | str = "cpu", seed: int = 0) -> None:
        check_planner_family(config.kind, family)
        super().__init__(config, action_low, action_high, device, seed)
        self.family = family
        self._low = torch.as_tensor(family.low, dtype=torch.float32, device=self.device)
        self._high = torch.as_tensor(family.high, dtype=torch.float32, device=self.device)
        self.phase = 0.0
        self.params: Tensor | None = None  # (P,), the parameters chosen at the last plan

    def reset(self) -> None:
        """Start a new gait (a new episode)."""
        self.phase, self.params = 0.0, None

    def _choose(self, evaluate: EvaluateFn, evaluate_fp32: EvaluateFn | None) -> tuple[Tensor, float]:
        cfg = self.config
        n, dim = cfg.n_candidates, self._low.numel()
        best, best_return = self.params, -math.inf
        mean = std = None
        for it in range(cfg.iterations):
            if it == 0:
                p = self._low + (self._high - self._low) * torch.rand(n, dim, generator=self._generator,
                                                                      device=self.device)
            else:
                p = mean + std * torch.randn(n, dim, generator=self._generator, device=self.device)
                p = torch.maximum(torch.minimum(p, self._high), self._low)
            if best is not None:
                p[0] = best  # the previous step's gait, then the best so far: never lost
            returns = evaluate(self.family.sequences(p, self.phase, cfg.horizon).float())
            scores = torch.nan_to_num(returns, nan=-math.inf)
            top = int(torch.argmax(scores))
            if float(scores[top]) > best_return or best is None:
                best, best_return = p[top].clone(), float(returns[top])
            elite = p[torch.topk(scores, min(cfg.elites, n)).indices]
            fit_mean, fit_std = elite.mean(0), elite.std(0, unbiased=False)
            mean = fit_mean if mean is None else cfg.momentum * mean + (1 - cfg.momentum) * fit_mean
            std = fit_std if std is None else cfg.momentum * std + (1 - cfg.momentum) * fit_std
        sequence = self.family.sequences(best[None], self.phase, cfg.horizon)[:, 0].float()
        self.params = best
        self.phase = math.fmod(self.phase + self.family.phase_step(best), 2 * math.pi)
        return sequence, best_return


PLANNER_CLASSES["gait"] = GaitPlanner

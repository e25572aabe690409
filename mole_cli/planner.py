"""Random-shooting model predictive control (paper appendix "Controller", Sec. 6 item 4).

At every step N candidate action sequences of horizon H are drawn uniformly from the action box,
rolled out through the learned dynamics all at once (one batched model call per horizon step),
scored by their summed predicted reward, and the first action of the best one is executed:

    i* = argmax_i  sum_{t'=t}^{t+H} r(ŝ_t'^i, a_t'^i, ŝ_t'+1^i),   ŝ_{p+1}^i = f_θ(ŝ_p^i, a_p^i)

With ``precision="bf16"`` the N rollouts run in bf16 and, given an fp32 ``predict``, the
``rescore`` best of them are rolled out again in fp32 and i* is chosen among those: near-ties
that bf16 rounding would reorder are decided at fp32, for 16/N of the plan's arithmetic (about
2 ms at the paper's size on 2 cores: small matmuls run below peak).

The planner knows nothing of MuJoCo or of the model's internals: it takes a batched ``predict``
callable (the agent passes :class:`~mole_cli.planning_forward.PlanningForward`'s, which casts
the weights to bf16 itself; any other runs under autocast) and a batched ``reward`` callable. Randomness comes from its own seeded generator.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from mole_cli.errors import MoleError

#: predict(obs, action) -> next_obs. Shapes: (N, S), (N, A) -> (N, S).
PredictFn = Callable[[Tensor, Tensor], Tensor]
#: reward(obs, action, next_obs) -> reward. Shapes: (N, S), (N, A), (N, S) -> (N,).
RewardFn = Callable[[Tensor, Tensor, Tensor], Tensor]

PRECISIONS = ("fp32", "bf16")


@dataclass(frozen=True)
class PlannerConfig:
    """Random-shooting settings (paper appendix: 1000 candidates, horizon 10)."""

    n_candidates: int = 1000  # candidate action sequences per plan (paper: 1000; GrBAL code: 500)
    horizon: int = 10  # control steps per candidate sequence (paper and GrBAL code: 10)
    precision: str = "fp32"  # "fp32", or "bf16": autocast for the model's forward, states fp32
    rescore: int = 16  # bf16 only: finalists re-scored in fp32 when an fp32 predict is given (0: off)

    def __post_init__(self) -> None:
        if self.n_candidates < 1 or self.horizon < 1 or self.rescore < 0:
            raise MoleError(
                f"planner needs n_candidates >= 1, horizon >= 1 and rescore >= 0, got {self.n_candidates}, "
                f"{self.horizon} and {self.rescore}"
            )
        if self.precision not in PRECISIONS:
            raise MoleError(f"unknown planner precision {self.precision!r}; valid choices: {', '.join(PRECISIONS)}")


@dataclass(frozen=True)
class PlanResult:
    """The chosen first action (A,), its sequence's predicted return, and the sequence (H, A)."""

    action: Tensor
    predicted_return: float
    sequence: Tensor
    diverged: bool = False  # every candidate's predicted return was NaN or infinite


class RandomShooting:
    """Random-shooting MPC over a fixed action box; replan every step with ``plan``.

    The candidate buffer (H, N, A) and the return buffer (N,) are allocated once; each plan
    refills them in place from the seeded generator, so plans cost no allocation of that size.
    """

    def __init__(
        self,
        config: PlannerConfig,
        action_low: Tensor,
        action_high: Tensor,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ) -> None:
        self.config = config
        self.device = torch.device(device)
        low = torch.as_tensor(action_low, dtype=torch.float32, device=self.device).reshape(-1)
        high = torch.as_tensor(action_high, dtype=torch.float32, device=self.device).reshape(-1)
        if low.shape != high.shape or not bool((high > low).all()):
            raise MoleError("planner action box needs action_low < action_high, element-wise and of one shape")
        self.action_low, self.action_high = low, high
        self._span = high - low
        self._generator = torch.Generator(device=self.device)
        self._generator.manual_seed(seed)
        n, h, a = config.n_candidates, config.horizon, low.numel()
        # Made inside inference mode: only ever touched there, and no autograd bookkeeping.
        with torch.inference_mode():
            self._actions = torch.empty(h, n, a, device=self.device)  # (H, N, A): step slices contiguous
            self._returns = torch.empty(n, device=self.device)
            self._start: Tensor | None = None  # (N, S), allocated on the first plan

    def _forward_context(self) -> contextlib.AbstractContextManager:
        if self.config.precision == "bf16":
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def plan(self, predict: PredictFn, reward: RewardFn, obs: Tensor,
             predict_fp32: PredictFn | None = None) -> PlanResult:
        """Choose the next action from state ``obs``.

        Shapes: obs (S,) -> action (A,), sequence (H, A). ``predict`` and ``reward`` are called
        once per horizon step on all N candidates; states stay fp32 between steps. In bf16,
        ``predict_fp32`` (the same model at fp32 weights) re-scores the ``rescore`` finalists.
        """
        n = self.config.n_candidates
        with torch.inference_mode():
            torch.rand(self._actions.shape, generator=self._generator, device=self.device, out=self._actions)
            self._actions.mul_(self._span).add_(self.action_low)
            obs = obs.to(device=self.device, dtype=torch.float32).reshape(-1)
            if self._start is None or self._start.shape[1] != obs.numel():
                self._start = torch.empty(n, obs.numel(), device=self.device)
            self._start.copy_(obs.expand(n, -1))
            self._rollout_return(predict, reward, self._actions, self._returns, self._forward_context)
            # A diverged model can predict NaN returns; never pick those.
            scores = torch.nan_to_num(self._returns, nan=-math.inf)
            m = min(self.config.rescore, n)
            if self.config.precision == "bf16" and m > 0 and predict_fp32 is not None:
                finalists = torch.topk(scores, m).indices
                rescored = self._rollout_return(predict_fp32, reward, self._actions[:, finalists],
                                                torch.empty(m, device=self.device), contextlib.nullcontext)
                pick = int(torch.argmax(torch.nan_to_num(rescored, nan=-math.inf)))
                best, best_return = int(finalists[pick]), float(rescored[pick])
            else:
                best = int(torch.argmax(scores))
                best_return = float(self._returns[best])
            best_sequence = self._actions[:, best]
        # Clones made outside inference mode are normal tensors, safe to feed to autograd later.
        sequence = best_sequence.clone()
        return PlanResult(action=sequence[0].clone(), predicted_return=best_return, sequence=sequence,
                          diverged=not math.isfinite(best_return))

    def _rollout_return(self, predict: PredictFn, reward: RewardFn, actions: Tensor, total: Tensor,
                        context: Callable[[], contextlib.AbstractContextManager]) -> Tensor:
        """Summed predicted reward of each sequence from the plan's start state, into ``total``.

        ``context`` wraps each model call (autocast for bf16); states are fp32 between steps.
        Shapes: actions (H, M, A), total (M,) -> total.
        """
        total.zero_()
        state = self._start[: actions.shape[1]]
        for step_actions in actions:
            with context():
                next_state = predict(state, step_actions)
            next_state = next_state.float()
            total.add_(reward(state, step_actions, next_state).float())
            state = next_state
        return total

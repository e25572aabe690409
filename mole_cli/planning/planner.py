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
callable (the agent passes :class:`~mole_cli.planning.forward.PlanningForward`'s, which casts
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


#: Planner kinds: the paper's random shooting, two sampling-based optimisers over raw actions, and
#: CEM over a task's gait parameters (``planning.gait``; robots with a gait family only).
PLANNERS = ("rs", "cem", "mppi", "gait")

#: Each kind's defaults. A budget is model evaluations per control step, n_candidates x iterations
#: sequences of `horizon` steps: every default spends the paper's 1000 x 10.
PLANNER_DEFAULTS: dict[str, dict] = {
    "rs": {},  # PlannerConfig's own defaults
    "cem": dict(n_candidates=200, iterations=5),
    "mppi": dict(n_candidates=500, iterations=2),
    "gait": dict(n_candidates=333, iterations=3),
}


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings. ``rs`` is the paper's (appendix: 1000 candidates, horizon 10).

    ``cem`` and ``mppi`` sample around a mean plan warm-started from the previous step's plan
    shifted by one step, with noise that is correlated in time (``smoothing``: the AR(1)
    coefficient between consecutive steps' noise, marginal variance kept): white noise at 100 Hz
    is averaged out by the robot within a few steps, so it barely explores gaits.
    """

    n_candidates: int = 1000  # candidate sequences per iteration (paper: 1000; GrBAL code: 500)
    horizon: int = 10  # control steps per candidate sequence (paper and GrBAL code: 10)
    precision: str = "fp32"  # "fp32", or "bf16": autocast for the model's forward, states fp32
    rescore: int = 16  # rs with bf16 only: finalists re-scored in fp32 when an fp32 predict is given (0: off)
    kind: str = "rs"  # one of PLANNERS
    iterations: int = 1  # sampling rounds per plan (cem, mppi)
    elites: int | None = None  # cem: best candidates the distribution is refitted to; None: a tenth (20 of 200)
    momentum: float = 0.1  # cem: weight of the old mean/std in each refit
    noise: float = 0.5  # cem: initial std, mppi: std, both as a fraction of the action box's half-width
    smoothing: float = 0.5  # cem, mppi: correlation between consecutive steps' noise (0: white)
    temperature: float = 0.1  # mppi: lambda, in standard deviations of the iteration's returns

    def __post_init__(self) -> None:
        if self.elites is None:
            object.__setattr__(self, "elites", max(1, self.n_candidates // 10))
        if self.kind not in PLANNERS:
            raise MoleError(f"unknown planner {self.kind!r}; valid choices: {', '.join(PLANNERS)}")
        if self.n_candidates < 1 or self.horizon < 1 or self.rescore < 0 or self.iterations < 1:
            raise MoleError(
                f"planner needs n_candidates >= 1, horizon >= 1, iterations >= 1 and rescore >= 0, got "
                f"{self.n_candidates}, {self.horizon}, {self.iterations} and {self.rescore}"
            )
        if self.precision not in PRECISIONS:
            raise MoleError(f"unknown planner precision {self.precision!r}; valid choices: {', '.join(PRECISIONS)}")
        if self.kind == "cem" and not 1 <= self.elites <= self.n_candidates:
            raise MoleError(f"cem needs 1 <= elites <= n_candidates, got {self.elites} of {self.n_candidates}")
        for name, value, low, high in (("momentum", self.momentum, 0.0, 1.0), ("smoothing", self.smoothing, 0.0, 1.0)):
            if not low <= value < high:  # NaN fails too
                raise MoleError(f"planner {name} must be in [{low}, {high}), got {value}")
        for name, value in (("noise", self.noise), ("temperature", self.temperature)):
            if not (value > 0 and math.isfinite(value)):
                raise MoleError(f"planner {name} must be a positive finite number, got {value}")

    @property
    def rescores(self) -> bool:
        """Whether plans re-score finalists in fp32 (random shooting in bf16 only), so need an fp32 predict."""
        return self.kind == "rs" and self.precision == "bf16" and self.rescore > 0

    @property
    def budget(self) -> int:
        """Model evaluations (one state, one action) per control step."""
        return self.n_candidates * self.iterations * self.horizon


def planner_config(kind: str = "rs", **overrides) -> PlannerConfig:
    """The ``kind``'s defaults with ``overrides`` (None values ignored) on top."""
    if kind not in PLANNER_DEFAULTS:
        raise MoleError(f"unknown planner {kind!r}; valid choices: {', '.join(PLANNERS)}")
    values = {**PLANNER_DEFAULTS[kind], **{k: v for k, v in overrides.items() if v is not None}}
    return PlannerConfig(kind=kind, **values)


@dataclass(frozen=True)
class PlanResult:
    """The chosen first action (A,), its sequence's predicted return, and the sequence (H, A)."""

    action: Tensor
    predicted_return: float
    sequence: Tensor
    diverged: bool = False  # every candidate's predicted return was NaN or infinite


#: evaluate(actions) -> returns. Shapes: (H, M, A) -> (M,); the score each sequence earns.
EvaluateFn = Callable[[Tensor], Tensor]


class Planner:
    """What every planner shares: the action box, a seeded generator, and model rollouts."""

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
        self._start: Tensor | None = None  # (N, S), allocated on the first plan

    def _forward_context(self) -> contextlib.AbstractContextManager:
        if self.config.precision == "bf16":
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def plan(self, predict: PredictFn, reward: RewardFn, obs: Tensor,
             predict_fp32: PredictFn | None = None) -> PlanResult:
        """Choose the next action from state ``obs``.

        Shapes: obs (S,) -> action (A,), sequence (H, A). ``predict`` and ``reward`` are called
        once per horizon step on all candidates of an iteration; states stay fp32 between steps.
        In bf16, ``predict_fp32`` (the same model at fp32 weights) re-scores random shooting's
        finalists.
        """
        n = self.config.n_candidates
        with torch.inference_mode():
            obs = obs.to(device=self.device, dtype=torch.float32).reshape(-1)
            if self._start is None or self._start.shape[1] != obs.numel():
                self._start = torch.empty(n, obs.numel(), device=self.device)
            self._start.copy_(obs.expand(n, -1))

            def evaluate(actions: Tensor) -> Tensor:
                return self._rollout_return(predict, reward, actions, self._forward_context)

            exact = None
            if self.config.rescores and predict_fp32 is not None:
                def exact(actions: Tensor) -> Tensor:
                    return self._rollout_return(predict_fp32, reward, actions, contextlib.nullcontext)

        return self.plan_with(evaluate, exact)

    def plan_with(self, evaluate: EvaluateFn, evaluate_fp32: EvaluateFn | None = None) -> PlanResult:
        """Choose the next action given a scorer of candidate sequences (a model, or a simulator)."""
        with torch.inference_mode():
            sequence, predicted_return = self._choose(evaluate, evaluate_fp32)
        # Clones made outside inference mode are normal tensors, safe to feed to autograd later.
        sequence = sequence.clone()
        return PlanResult(action=sequence[0].clone(), predicted_return=predicted_return, sequence=sequence,
                          diverged=not math.isfinite(predicted_return))

    def _choose(self, evaluate: EvaluateFn, evaluate_fp32: EvaluateFn | None) -> tuple[Tensor, float]:
        """The chosen sequence (H, A) and its predicted return, computed in inference mode."""
        raise NotImplementedError

    def _rollout_return(self, predict: PredictFn, reward: RewardFn, actions: Tensor,
                        context: Callable[[], contextlib.AbstractContextManager]) -> Tensor:
        """Summed predicted reward of each sequence from the plan's start state.

        ``context`` wraps each model call (autocast for bf16); states are fp32 between steps.
        Shapes: actions (H, M, A) -> (M,).
        """
        total = torch.zeros(actions.shape[1], device=self.device)
        state = self._start[: actions.shape[1]]
        for step_actions in actions:
            with context():
                next_state = predict(state, step_actions)
            next_state = next_state.float()
            total.add_(reward(state, step_actions, next_state).float())
            state = next_state
        return total


class RandomShooting(Planner):
    """Random-shooting MPC over a fixed action box; replan every step with ``plan``.

    The candidate buffer (H, N, A) is allocated once; each plan refills it in place from the
    seeded generator, so plans cost no allocation of that size.
    """

    def __init__(self, config: PlannerConfig, action_low: Tensor, action_high: Tensor,
                 device: torch.device | str = "cpu", seed: int = 0) -> None:
        super().__init__(config, action_low, action_high, device, seed)
        with torch.inference_mode():  # only ever touched there: no autograd bookkeeping
            self._actions = torch.empty(config.horizon, config.n_candidates, self.action_low.numel(),
                                        device=self.device)  # (H, N, A): step slices contiguous

    def _choose(self, evaluate: EvaluateFn, evaluate_fp32: EvaluateFn | None) -> tuple[Tensor, float]:
        n = self.config.n_candidates
        torch.rand(self._actions.shape, generator=self._generator, device=self.device, out=self._actions)
        self._actions.mul_(self._span).add_(self.action_low)
        returns = evaluate(self._actions)
        # A diverged model can predict NaN returns; never pick those.
        scores = torch.nan_to_num(returns, nan=-math.inf)
        m = min(self.config.rescore, n)
        if evaluate_fp32 is not None and m > 0:
            finalists = torch.topk(scores, m).indices
            rescored = evaluate_fp32(self._actions[:, finalists])
            pick = int(torch.argmax(torch.nan_to_num(rescored, nan=-math.inf)))
            best, best_return = int(finalists[pick]), float(rescored[pick])
        else:
            best = int(torch.argmax(scores))
            best_return = float(returns[best])
        return self._actions[:, best], best_return


class SamplingPlanner(Planner):
    """CEM or MPPI around a mean plan that is warm-started from the previous step's.

    Each iteration draws ``n_candidates`` sequences  a = clip(μ + σ·ε), with ε time-correlated
    (ε_0 = z_0, ε_t = β ε_{t-1} + sqrt(1 - β²) z_t, z ~ N(0, I)), and refits μ:

    - CEM: μ, σ <- momentum·(μ, σ) + (1 - momentum)·(mean, std of the ``elites`` best sequences);
      the first action of the best sequence evaluated in the plan is executed.
    - MPPI: μ <- Σ_i w_i a_i with w = softmax((R - max R) / (λ·std R)), λ = ``temperature``
      (scale-free: the same λ works for rewards of any size); μ's first action is executed.

    The first candidate of every iteration is μ itself, so a good warm start is never lost.
    """

    def __init__(self, config: PlannerConfig, action_low: Tensor, action_high: Tensor,
                 device: torch.device | str = "cpu", seed: int = 0) -> None:
        super().__init__(config, action_low, action_high, device, seed)
        self._half = self._span / 2
        self._mean: Tensor | None = None  # (H, A), the plan carried to the next step

    def reset(self) -> None:
        """Forget the warm start (a new episode)."""
        self._mean = None

    def _noise(self, n: int) -> Tensor:
        h, a = self.config.horizon, self.action_low.numel()
        z = torch.randn(h, n, a, generator=self._generator, device=self.device)
        beta = self.config.smoothing
        if beta > 0:
            scale = math.sqrt(1.0 - beta * beta)
            for t in range(1, h):
                z[t].mul_(scale).add_(z[t - 1], alpha=beta)
        return z

    def _choose(self, evaluate: EvaluateFn, evaluate_fp32: EvaluateFn | None) -> tuple[Tensor, float]:
        cfg = self.config
        centre = (self.action_low + self.action_high) / 2
        if self._mean is None:
            mean = centre.expand(cfg.horizon, -1).clone()
        else:  # shift by one step; the last step repeats
            mean = torch.cat([self._mean[1:], self._mean[-1:]])
        std = (cfg.noise * self._half).expand(cfg.horizon, -1).clone()
        best_return, best = -math.inf, mean.clone()
        weighted_return = math.nan
        for _ in range(cfg.iterations):
            actions = mean.unsqueeze(1) + std.unsqueeze(1) * self._noise(cfg.n_candidates)
            actions[:, 0] = mean
            actions = torch.maximum(torch.minimum(actions, self.action_high), self.action_low)
            returns = evaluate(actions)
            scores = torch.nan_to_num(returns, nan=-math.inf)
            top = int(torch.argmax(scores))
            if float(scores[top]) > best_return or not math.isfinite(best_return):
                best_return, best = float(returns[top]), actions[:, top].clone()
            if cfg.kind == "cem":
                elite = actions[:, torch.topk(scores, cfg.elites).indices]
                mean = cfg.momentum * mean + (1 - cfg.momentum) * elite.mean(1)
                std = cfg.momentum * std + (1 - cfg.momentum) * elite.std(1, unbiased=False)
            else:
                weights = mppi_weights(scores, cfg.temperature)
                mean = torch.einsum("n,hna->ha", weights, actions)
                weighted_return = float((weights * torch.nan_to_num(returns, nan=0.0)).sum())
        self._mean = mean
        if cfg.kind == "cem":
            return best, best_return
        return mean, (weighted_return if math.isfinite(best_return) else math.nan)


def mppi_weights(scores: Tensor, temperature: float) -> Tensor:
    """MPPI's weights: softmax((R - max R) / (λ·std R)); uniform where every R is equal.

    Non-finite returns (a diverged model) get weight 0; if all are, the weights are uniform.
    """
    finite = torch.isfinite(scores)
    if not bool(finite.any()):
        return torch.full_like(scores, 1.0 / scores.numel())
    r = torch.where(finite, scores, torch.tensor(-math.inf, device=scores.device))
    spread = float(r[finite].std(unbiased=False)) if int(finite.sum()) > 1 else 0.0
    if spread <= 0:
        return finite.float() / finite.sum()
    return torch.softmax((r - r[finite].max()) / (temperature * spread), dim=0)


#: The class of each planner kind; ``planning.gait`` adds ``gait`` (the package imports it).
PLANNER_CLASSES: dict[str, type[Planner]] = {"rs": RandomShooting, "cem": SamplingPlanner, "mppi": SamplingPlanner}


def make_planner(config: PlannerConfig, action_low, action_high, device: torch.device | str = "cpu",
                 seed: int = 0, family=None) -> Planner:
    """The planner ``config.kind`` names, seeded; ``family`` is the task's gait family (planner ``gait``)."""
    extra = {"family": family} if config.kind == "gait" else {}
    return PLANNER_CLASSES[config.kind](config, torch.as_tensor(action_low), torch.as_tensor(action_high),
                                        device=device, seed=seed, **extra)


def parse_planner_settings(text: str) -> dict:
    """``"iterations=2,smoothing=0.5"`` -> {"iterations": 2, "smoothing": 0.5}, names checked."""
    import dataclasses

    fields = {f.name: f.type for f in dataclasses.fields(PlannerConfig)}
    out: dict = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in fields or key == "kind":
            valid = ", ".join(k for k in fields if k != "kind")
            raise MoleError(f"bad planner setting {item!r}; use key=value with keys: {valid}")
        try:
            out[key] = value.strip() if key == "precision" else (
                int(value) if str(fields[key]).startswith("int") else float(value))
        except ValueError:
            raise MoleError(f"planner setting {key} needs a number, got {value!r}") from None
    return out

"""MOLe's online mixture of meta-trained models: EM with a CRP prior (paper Sec. 4, Algorithm 1).

Per time step t, with θ_t(T_i) the components, θ* the meta-trained prior and the newest window:

  1. new-task proposal: θ_new = θ* − η ∇ loss(θ*, older window)      (Sec. 6 item 3)
  2. E step:  P(T_i | newest) ∝ p_θi(newest) · P_CRP(T_i), new task included   (Eq. e-step)
  3. keep θ_new only if its posterior beats every existing component's
  4. M step:  θ_i ← θ_i − β · P(T_i | newest) · ∇ loss(θ_i, newest), one step per component
     (Eq. m-step; ``m_steps`` repeats it from the updated parameters), from the pre-update parameters
  5. plan with T* = the component with the lowest loss on the newest window after the update.

Algorithm 1 updates, then (if a component was added) recomputes the posteriors and the updates
from the pre-update parameters; deciding on the proposal first and updating once is the same
computation. With ``em_iters > 1`` the M step is rolled back and E and M are redone with the
updated parameters' likelihoods, as Sec. 4.2 describes.

Beyond the paper (defaults off): ``score_window`` m scores the E step on the newest m
transitions only. The newest K overlap the windows of the K−1 steps before, which every
component has already learned from, so on them a component looks better than it predicts while
the proposal is judged on data it never saw; the newest m transitions nobody learned from yet.
``proposal_window`` and ``proposal_steps`` give the proposal its own window (just before the
E step's) and several SGD steps from θ*.

Scoring the newest m is not yet out of sample: transition t−1 was in the window of step t−1's M
step, so of the newest m only the very newest is unseen, and an incumbent that adapts fast
learns a new task within a few steps, before a proposal can beat it there. ``holdout`` takes the
E step's window out of the M step (components learn from a transition only once it has left
the newest m), so every component and the proposal are scored on transitions none of them
learned from, at the price of adapting m steps later.

The mixture is generic: any ``LossFn`` over ``Transitions`` (a mean normalised MSE for MOLe's
dynamics model), no MuJoCo, no I/O. Parameters are plain ``dict[str, Tensor]``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import torch
from torch import Tensor
from torch.func import vmap

from mole_cli.errors import MoleError
from mole_cli.learning.functional import (
    INNER_LR,
    LossFn,
    Params,
    StepSize,
    clone_params,
    sgd_step,
    step_for,
)
from mole_cli.learning.transitions import Transitions
from mole_cli.online.crp import CRPCounts

LIKELIHOODS = ("gaussian", "temperature")
ACTIVE_RULES = ("loss", "posterior")


@dataclass(frozen=True)
class MixtureConfig:
    """Settings of the online mixture; the defaults follow the paper."""

    alpha: float = 1.0  # CRP concentration α (paper Table "run-time": 1; original code: 1)
    lr: StepSize = INNER_LR  # M-step step size β (one, or one per parameter tensor), scaled by each component's posterior (paper: 0.01; code: 0.01)
    likelihood: str = "gaussian"  # "gaussian": log p = -0.5·n_values·mse/σ² (paper); "temperature": -mse/temperature (code)
    temperature: float = 0.02  # temperature on the mean normalised MSE (original code: 0.02)
    sigma2: float = 1.0  # constant variance σ² of the Gaussian, in normalised units (paper: unstated)
    crp_window: int | None = None  # clear the CRP counts every this many steps (paper: None, cumulative; code: 20)
    max_components: int | None = None  # no new task is proposed once this many exist (paper: None; code: 5)
    em_iters: int = 1  # E+M rounds per time step, rolling back the M step in between (paper: 1)
    proposal_lr: StepSize = INNER_LR  # step size η adapting θ* into a new-task proposal (paper: inner lr 0.01)
    vectorize: bool = False  # E step: all components' losses in one torch.func.vmap call (stacks them)
    min_update_prob: float = 1e-6  # skip the M step of components with P below this (0: update every one)
    score_window: int | None = None  # E step on the newest this many transitions (paper and code: None, the whole newest K)
    proposal_window: int | None = None  # transitions the proposal adapts on, just before the E step's (paper: None, K)
    proposal_steps: int = 1  # SGD steps from θ* that make the proposal (paper: 1)
    active_rule: str = "loss"  # plan with: "loss", the lowest loss on the newest K after the update (code); "posterior", the MAP task (paper)
    holdout: bool = False  # M step on the newest K minus the E step's window, which then no component has learned from (paper: False)
    m_steps: int = 1  # SGD steps of each component's M step per time step, each from the last (paper: 1)

    def __post_init__(self) -> None:
        if self.likelihood not in LIKELIHOODS:
            raise MoleError(f"unknown likelihood {self.likelihood!r}; valid choices: {', '.join(LIKELIHOODS)}")
        for name in ("alpha", "temperature", "sigma2"):  # `not v > 0` also refuses NaN
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise MoleError(f"mixture {name} must be a finite number > 0, got {value}")
        for name in ("lr", "proposal_lr"):
            value = getattr(self, name)
            sizes = value.values() if isinstance(value, dict) else [value]
            if not all(math.isfinite(float(v)) and float(v) >= 0 for v in sizes):
                raise MoleError(f"mixture {name} must be a finite number >= 0, got {value}")
        if self.crp_window is not None and self.crp_window < 1:
            raise MoleError(f"mixture crp_window must be >= 1 or None, got {self.crp_window}")
        if self.em_iters < 1:
            raise MoleError(f"mixture em_iters must be >= 1, got {self.em_iters}")
        if not 0.0 <= self.min_update_prob < 1.0:
            raise MoleError(f"mixture min_update_prob must be in [0, 1), got {self.min_update_prob}")
        if self.active_rule not in ACTIVE_RULES:
            raise MoleError(f"unknown active_rule {self.active_rule!r}; valid choices: {', '.join(ACTIVE_RULES)}")
        for name in ("score_window", "proposal_window"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise MoleError(f"mixture {name} must be >= 1 or None, got {value}")
        if self.proposal_steps < 1:
            raise MoleError(f"mixture proposal_steps must be >= 1, got {self.proposal_steps}")
        if self.m_steps < 1:
            raise MoleError(f"mixture m_steps must be >= 1, got {self.m_steps}")
        if self.max_components is not None and self.max_components < 1:
            raise MoleError(f"mixture max_components must be >= 1 or None, got {self.max_components}")
        if self.holdout and self.score_window is None:
            raise MoleError("mixture holdout needs a score_window (the transitions it holds out of the M step)")


def parse_mixture_settings(text: str) -> dict:
    """``"key=value,key=value"`` -> validated MixtureConfig overrides (CLI form); "" -> {}."""
    fields = {f.name: f for f in dataclasses.fields(MixtureConfig) if f.name != "vectorize"}
    out: dict = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        key, sep, raw = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in fields:
            raise MoleError(f"bad mixture setting {item!r}; form key=value with key one of {', '.join(fields)}")
        raw = raw.strip()
        default = getattr(MixtureConfig(), key)
        try:
            if raw.lower() == "none" and key in ("crp_window", "max_components", "score_window", "proposal_window"):
                value = None
            elif key in ("likelihood", "active_rule"):
                value = raw
            elif key == "holdout":
                value = {"1": True, "true": True, "0": False, "false": False}[raw.lower()]
            elif key in ("crp_window", "max_components", "em_iters", "score_window", "proposal_window",
                         "proposal_steps", "m_steps"):
                value = int(raw)
            else:
                value = float(raw)
        except KeyError:
            raise MoleError(f"mixture setting {key} needs true or false (1 or 0), got {raw!r}") from None
        except ValueError:
            raise MoleError(f"mixture setting {key} needs a {'whole number' if isinstance(default, int) else 'number'}, "
                            f"got {raw!r}") from None
        out[key] = value
    MixtureConfig(**out)  # validates ranges and choices
    return out


@dataclass(frozen=True)
class MixtureStep:
    """What one online step did. Shapes: probs, losses, losses_before (n_components,)."""

    probs: Tensor  # posterior P(T_i | newest) used in the M step, sums to 1 (float64)
    active: int  # the component to plan with (``active_rule``: lowest post-update loss, or the MAP task)
    created: bool  # a new component was added at this step (it is the last one)
    n_components: int
    losses: Tensor  # loss of each component on the E step's window after the update
    losses_before: Tensor  # the same before the update (the E step's losses)
    events: list[str] = field(default_factory=list)  # rolled-back updates and other anomalies


def log_likelihood(losses: Tensor, config: MixtureConfig, n_values: int) -> Tensor:
    """Log-likelihood of a window from each component's mean loss, up to a shared constant.

    Shapes: losses (n,) -> (n,). Non-finite losses get log-likelihood -inf (posterior 0).
    """
    losses = losses.detach().to(torch.float64)
    if config.likelihood == "temperature":
        ll = -losses / config.temperature
    else:
        ll = -0.5 * n_values * losses / config.sigma2
    return torch.where(torch.isfinite(ll), ll, torch.full_like(ll, -math.inf))


def posterior(log_lik: Tensor, prior: Tensor) -> Tensor:
    """E step: P_i ∝ p_i · prior_i, computed in log space (paper Eq. e-step).

    Shapes: log_lik (n,), prior (n,) -> (n,). If no component has a finite likelihood the
    posterior falls back to the prior.
    """
    logits = log_lik + torch.log(prior.to(log_lik.dtype))
    if not bool(torch.isfinite(logits).any()):
        return prior.to(log_lik.dtype) / prior.sum()
    return torch.exp(logits - torch.logsumexp(logits, dim=0))


class OnlineMixture:
    """A growing mixture of parameter sets adapted online by EM with a CRP prior.

    ``loss_fn(params, batch)`` is a scalar mean loss (MOLe: mean normalised MSE); ``prior`` is θ*.
    ``n_values_per_transition`` (the Gaussian likelihood's value count per transition) defaults
    to the width of ``next_obs`` in the first window seen.
    """

    def __init__(
        self,
        loss_fn: LossFn,
        prior: Params,
        config: MixtureConfig = MixtureConfig(),
        n_values_per_transition: int | None = None,
    ) -> None:
        self.loss_fn = loss_fn
        self.prior = clone_params(prior)
        self.config = config
        self.n_values_per_transition = n_values_per_transition
        self.components: list[Params] = [clone_params(prior)]
        self.crp = CRPCounts(config.alpha, config.crp_window)
        self.active = 0
        self.t = 0  # time steps seen

    @property
    def counts(self) -> Tensor:
        """Expected data points per component (summed posteriors). Shapes: (n_components,)."""
        return self.crp.counts.clone()

    @property
    def n_components(self) -> int:
        return len(self.components)

    def params_for_planning(self) -> Params:
        return self.components[self.active]

    # -- losses and gradients over a list of parameter sets -------------------------------------

    def _grad_and_value(self, params: Params, batch: Transitions) -> tuple[Tensor, Params]:
        names = list(params)
        leaves = [params[k].detach().requires_grad_(True) for k in names]
        with torch.enable_grad():
            loss = self.loss_fn(dict(zip(names, leaves)), batch)
            g = torch.autograd.grad(loss, leaves)
        return loss.detach(), dict(zip(names, g))

    def _values(self, params: list[Params], batch: Transitions) -> Tensor:
        """Loss of each parameter set. Shapes: -> (n,)."""
        with torch.no_grad():
            if self.config.vectorize and len(params) > 1:
                return vmap(lambda p: self.loss_fn(p, batch))(_stack(params))
            return torch.stack([self.loss_fn(p, batch) for p in params])

    # -- the online step --------------------------------------------------------------------------

    def _m_step(self, base: list[Params], probs: Tensor, before: Tensor, grads: dict[int, Params],
                batch: Transitions, score: Transitions, events: list[str]) -> tuple[list[Params], Tensor]:
        """θ_i ← θ_i − β P_i ∇loss_i(newest) from the pre-update ``base`` (paper Eq. m-step).

        Returns the updated components and their losses on ``score``, the E step's window
        (``before`` holds the pre-update ones). A component whose P_i is
        below ``min_update_prob`` keeps its parameters and loss: its step would be smaller than
        β·P_i·∇, below fp32 resolution for the default 1e-6, and skipping it means a step costs
        one forward pass per component plus a backward pass only for the few that explain the
        data. ``grads`` caches gradients across EM rounds. An update whose loss is NaN or
        infinite is rolled back and reported (a non-finite weight always makes the loss
        non-finite, IEEE 0·NaN = NaN, so this one check covers every weight).
        """
        updated, after = list(base), before.clone()
        for i in torch.nonzero(probs >= self.config.min_update_prob).flatten().tolist():
            if i not in grads:
                grads[i] = self._grad_and_value(base[i], batch)[1]
            p, new, g = float(probs[i]), base[i], grads[i]
            for s in range(self.config.m_steps):  # m_steps > 1: each step from the last one's parameters
                if s:
                    g = self._grad_and_value(new, batch)[1]
                new = {k: v - step_for(self.config.lr, k) * p * g[k] for k, v in new.items()}
            loss = self._values([new], score)[0]
            if not bool(torch.isfinite(loss)):
                events.append(f"t={self.t}: component {i} non-finite after the M step; update rolled back")
                continue
            updated[i], after[i] = new, loss
        return updated, after

    def _propose(self, older: Transitions, events: list[str]) -> Params | None:
        """θ* adapted one step on the older window, or None if no proposal can be made now."""
        cap = self.config.max_components
        if self.t == 0 or len(older) == 0 or (cap is not None and self.n_components >= cap):
            return None
        proposal = self.prior
        for _ in range(self.config.proposal_steps):
            proposal = sgd_step(self.loss_fn, proposal, older, self.config.proposal_lr)
        return proposal

    def _windows(self, newest: Transitions, older: Transitions) -> tuple[Transitions, Transitions]:
        """The E step's window and the proposal's: with ``score_window`` m, the newest m
        transitions, else all of ``newest``; the proposal's is the ``proposal_window`` (default
        len(newest)) transitions just before the E step's, from ``older`` and ``newest``."""
        m, n = self.config.score_window, len(newest)
        size = self.config.proposal_window or n
        if m is None or m >= n:
            score, before = newest, older
        else:
            score, before = newest[n - m:], (Transitions.cat([older, newest[:n - m]]) if len(older) else older)
        return score, before[max(0, len(before) - size):]

    def step(self, newest: Transitions, older: Transitions) -> MixtureStep:
        """One time step of Algorithm 1 on the newest K transitions and an older, separate K.

        Shapes: newest and older are Transitions of (K, ·); ``older`` may be empty (early in a
        trial), then no new task is proposed. The very first step assigns the window to the
        initial component θ* (the CRP has no past steps to weigh yet).
        """
        if len(newest) == 0:
            raise MoleError("the mixture step needs at least one transition in the newest window")
        if self.n_values_per_transition is None:
            self.n_values_per_transition = int(newest.next_obs.shape[-1])
        score, older = self._windows(newest, older)
        n_values = len(score) * self.n_values_per_transition
        events: list[str] = []

        base = list(self.components)
        proposal = self._propose(older, events)
        candidates = base + ([proposal] if proposal is not None else [])
        # The component that planned last step is the one most likely to take an M step now:
        # when the E step scores the whole newest window, its loss comes with its gradient (one
        # pass instead of a forward now and another later).
        grads: dict[int, Params] = {}
        if self.active < len(base) and not self.config.vectorize and score is newest:
            a = self.active
            value, grads[a] = self._grad_and_value(base[a], newest)
            others = candidates[:a] + candidates[a + 1:]
            rest = self._values(others, newest) if others else value.new_zeros(0)
            losses_before = torch.cat([rest[:a], value.reshape(1), rest[a:]])
        else:
            losses_before = self._values(candidates, score)
        if proposal is not None and not bool(torch.isfinite(losses_before[-1])):
            # Its E-step loss is the finiteness check: a NaN proposal gets posterior 0 anyway.
            events.append(f"t={self.t}: new-task proposal non-finite; not proposed")

        created = False
        if self.t == 0:
            prior = torch.ones(1, dtype=torch.float64)
            probs = prior
        else:
            prior = self.crp.prior(include_new=proposal is not None)
            probs = posterior(log_likelihood(losses_before, self.config, n_values), prior)
            n = len(base)
            created = proposal is not None and bool(probs[n] > probs[:n].max())
            if created:
                base = candidates  # the proposal is now a component; its prior is the new-task prior
            elif proposal is not None:
                prior = self.crp.prior(include_new=False)
                probs = posterior(log_likelihood(losses_before[:n], self.config, n_values), prior)
                losses_before = losses_before[:n]

        learn = newest[:len(newest) - len(score)] if self.config.holdout else newest
        if len(learn):
            updated, losses_after = self._m_step(base, probs, losses_before, grads, learn, score, events)
        else:  # holdout early in a trial: every transition is still in the E step's window
            updated, losses_after = list(base), losses_before.clone()
        for _ in range(1, self.config.em_iters if len(learn) else 1):
            # Roll back: redo E with the updated parameters, then M from the pre-update ones.
            probs = posterior(log_likelihood(losses_after, self.config, n_values), prior)
            updated, losses_after = self._m_step(base, probs, losses_before, grads, learn, score, events)

        self.components = [{k: v.detach() for k, v in p.items()} for p in updated]
        self.crp.record(probs)
        if self.config.active_rule == "posterior":
            self.active = int(torch.argmax(probs))
        else:
            scores = torch.nan_to_num(losses_after.detach(), nan=math.inf)
            self.active = int(torch.argmin(scores))
        self.t += 1
        return MixtureStep(
            probs=probs.detach().clone(),
            active=self.active,
            created=created,
            n_components=self.n_components,
            losses=losses_after.detach(),
            losses_before=losses_before.detach(),
            events=events,
        )


def _stack(params: list[Params]) -> Params:
    return {k: torch.stack([p[k].detach() for p in params]) for k in params[0]}

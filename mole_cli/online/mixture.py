"""MOLe's online mixture of meta-trained models: EM with a CRP prior (paper Sec. 4, Algorithm 1).

Per time step t, with θ_t(T_i) the components, θ* the meta-trained prior and the newest window:

  1. new-task proposal: θ_new = θ* − η ∇ loss(θ*, older window)      (Sec. 6 item 3)
  2. E step:  P(T_i | newest) ∝ p_θi(newest) · P_CRP(T_i), new task included   (Eq. e-step)
  3. keep θ_new only if its posterior beats every existing component's
  4. M step:  θ_i ← θ_i − β · P(T_i | newest) · ∇ loss(θ_i, newest), one step per component
     (Eq. m-step; ``m_steps`` repeats it from the updated parameters), from the pre-update parameters;
     with ``optimizer`` adam, an Adam step per component scaled by its posterior, each component
     keeping its own Adam state (learning/online_optimizer.py); with ``anchor`` ρ > 0 the step
     starts a fraction ρ·P_i of the way back to the component's opening parameters (not the paper's)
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

``detector="cusum"`` (change.py) watches the planning component's error on the newest
transition, which no component has learned from yet; when it jumps (Page's CUSUM), the component
is rolled back to its parameters at the estimated change point and kept out of the M step for
one window (K steps), so it cannot learn the new task before the E step has compared it, the
other components and a proposal adapted on the new task's transitions. The proposal's window is
older than the E step's, so a component opened just after an alarm was fitted mostly on the old
task; with ``adapt_from_change`` it then learns from the transitions since the alarm's onset
(change.py) only: ``proposal_steps`` SGD steps on them when it is opened, and its M steps on them until
they fill the newest window (instead of a window still holding the old task's transitions).

The mixture is generic: any ``LossFn`` over ``Transitions`` (a mean normalised MSE for MOLe's
dynamics model), no MuJoCo, no I/O. Parameters are plain ``dict[str, Tensor]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor
from torch.func import vmap

from mole_cli.errors import MoleError
from mole_cli.learning.functional import (
    LossFn,
    Params,
    clip_grads,
    clone_params,
    sgd_step,
    value_and_grads,
)
from mole_cli.learning.online_optimizer import (
    AdamState,
    apply_step,
    init_state,
    parse_optimizer,
    pull_back,
)
from mole_cli.learning.transitions import Transitions
from mole_cli.online.change import CusumDetector
from mole_cli.online.crp import CRPCounts
from mole_cli.online.mixture_config import MixtureConfig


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
        self.optimizer = parse_optimizer(config.optimizer)
        self.states: list[AdamState | None] = [init_state(self.optimizer, prior)]  # one per component
        self.starts: list[Params] = [self.prior]  # each component's opening parameters, its anchor
        self.crp = CRPCounts(config.alpha, config.crp_window, config.crp_forget)
        self.active = 0
        self.t = 0  # time steps seen
        self.detector = (CusumDetector(config.cusum_threshold, config.cusum_ratio, config.cusum_rate)
                         if config.detector == "cusum" else None)
        self._watched = 0  # the component whose error the detector follows
        self._snapshot: Params | None = None  # its parameters at the detector's last S = 0
        self._held: int | None = None  # a component rolled back and kept out of the M step ...
        self._hold_until = 0  # ... until this step
        self._change_at: int | None = None  # the step before the last alarm's onset (transitions after it are new)
        self._young: int | None = None  # a component opened after that alarm, learning from the change on

    @property
    def counts(self) -> Tensor:
        """Expected data points per component (summed posteriors). Shapes: (n_components,)."""
        return self.crp.counts.clone()

    @property
    def n_components(self) -> int:
        return len(self.components)

    def params_for_planning(self) -> Params:
        return self.components[self.active]

    def set_components(self, components: list[Params]) -> None:
        """Replace the components (each with a fresh optimiser state), e.g. to start from a
        mixture that has run a while."""
        self.components = [clone_params(p) for p in components]
        self.states = [init_state(self.optimizer, p) for p in self.components]
        self.starts = list(self.components)

    # -- losses and gradients over a list of parameter sets -------------------------------------

    def _values(self, params: list[Params], batch: Transitions) -> Tensor:
        """Loss of each parameter set. Shapes: -> (n,)."""
        with torch.no_grad():
            if self.config.vectorize and len(params) > 1:
                return vmap(lambda p: self.loss_fn(p, batch))(_stack(params))
            return torch.stack([self.loss_fn(p, batch) for p in params])

    # -- the online step --------------------------------------------------------------------------

    def _m_step(self, base: list[Params], probs: Tensor, before: Tensor, grads: dict[int, Params],
                batch: Transitions, score: Transitions, events: list[str],
                states: list[AdamState | None], own: dict[int, Transitions] | None = None,
                ) -> tuple[list[Params], Tensor, list[AdamState | None]]:
        """θ_i ← θ_i − β P_i ∇loss_i(newest) from the pre-update ``base`` (paper Eq. m-step).

        Returns the updated components, their losses on ``score``, the E step's window
        (``before`` holds the pre-update ones), and their optimiser states. A component whose P_i is
        below ``min_update_prob`` keeps its parameters and loss: its step would be smaller than
        β·P_i·∇, below fp32 resolution for the default 1e-6, and skipping it means a step costs
        one forward pass per component plus a backward pass only for the few that explain the
        data. ``grads`` caches gradients across EM rounds (at ``base``; an anchored step begins
        elsewhere and takes its own). An update whose loss is NaN or
        infinite is rolled back and reported (a non-finite weight always makes the loss
        non-finite, IEEE 0·NaN = NaN, so this one check covers every weight). ``own`` gives a
        component its own data instead of ``batch`` (one opened after a change: the transitions
        since it); a component whose own data are empty keeps its parameters.
        """
        updated, after, states = list(base), before.clone(), list(states)
        for i in torch.nonzero(probs >= self.config.min_update_prob).flatten().tolist():
            if i == self._held:
                continue
            data = (own or {}).get(i, batch)
            if len(data) == 0:
                continue
            p, new, state = float(probs[i]), base[i], states[i]
            rate = self.config.anchor * p
            if rate > 0:
                new = pull_back(new, self.starts[i], rate)
            elif i not in grads:
                grads[i] = value_and_grads(self.loss_fn, base[i], data)[1]
            g = grads[i] if rate <= 0 else None
            for s in range(self.config.m_steps):  # m_steps > 1: each step from the last one's parameters
                if s or g is None:
                    g = value_and_grads(self.loss_fn, new, data)[1]
                g = clip_grads(g, self.config.max_grad_norm)
                new, state = apply_step(self.optimizer, new, g, state, self.config.lr, p)
            loss = self._values([new], score)[0]
            if not bool(torch.isfinite(loss)):
                events.append(f"t={self.t}: component {i} non-finite after the M step; update rolled back")
                continue
            updated[i], after[i], states[i] = new, loss, state
        return updated, after, states

    def _propose(self, older: Transitions, events: list[str]) -> Params | None:
        """θ* adapted one step on the older window, or None if no proposal can be made now."""
        cap = self.config.max_components
        if self.t == 0 or len(older) == 0 or (cap is not None and self.n_components >= cap):
            return None
        return self._adapt(self.prior, older)

    def _adapt(self, params: Params, batch: Transitions) -> Params:
        """``proposal_steps`` SGD steps of ``proposal_lr`` on ``batch``: how a new task's parameters are fit."""
        for _ in range(self.config.proposal_steps):
            params = sgd_step(self.loss_fn, params, batch, self.config.proposal_lr, max_norm=self.config.max_grad_norm)
        return params

    def _since_change(self, batch: Transitions, lag: int) -> Transitions:
        """The transitions of ``batch`` after the change point; its last is ``lag`` steps old."""
        n, new = len(batch), self.t - lag - self._change_at
        return batch[n - min(n, max(new, 0)):]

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

    def _watch(self, newest: Transitions, events: list[str]) -> None:
        """The change detector (``detector="cusum"``, change.py): score the planning component on the
        newest transition, which nobody has learned from yet; on an alarm roll it back to its
        parameters at the estimated change point and hold it out of the M step for K steps."""
        det = self.detector
        if self._held is not None and self.t >= self._hold_until:
            self._held = None
            det.reset()  # its error level on the new data is its new reference
        if self._held is not None:
            return
        if self.active != self._watched:
            self._watched, self._snapshot = self.active, None
            det.reset()
        last = newest[len(newest) - 1:]
        error = float(self._values([self.components[self.active]], last)[0])
        if self.config.cusum_relative:  # θ*'s error on the same transition carries the state's share
            error /= max(float(self._values([self.prior], last)[0]), 1e-12)
        alarm = det.update(self.t, error)
        if alarm is not None and self._snapshot is not None:
            self.components[self._watched] = self._snapshot
            self.states[self._watched] = init_state(self.optimizer, self._snapshot)  # its moments are the new task's
            # Held for one window from the alarm: by then the proposal has adapted on transitions
            # from after the change, whose estimate (the last S = 0) is often well before it.
            self._held, self._hold_until = self._watched, self.t + len(newest)
            self._change_at = alarm.onset - 1
            events.append(f"t={self.t}: change detected (CUSUM {alarm.statistic:.1f}); component {self._watched} "
                          f"rolled back to step {alarm.since} and held out of the M step until step {self._hold_until}")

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

        if self.detector is not None and self.t > 0:
            self._watch(newest, events)
        base, states = list(self.components), list(self.states)
        proposal = self._propose(older, events)
        candidates = base + ([proposal] if proposal is not None else [])
        # The component that planned last step is the one most likely to take an M step now:
        # when the E step scores the whole newest window, its loss comes with its gradient (one
        # pass instead of a forward now and another later).
        grads: dict[int, Params] = {}
        if (self.active < len(base) and self.active not in (self._held, self._young) and not self.config.vectorize
                and score is newest):
            a = self.active
            value, grads[a] = value_and_grads(self.loss_fn, base[a], newest)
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
                states.append(init_state(self.optimizer, proposal))
            elif proposal is not None:
                prior = self.crp.prior(include_new=False)
                probs = posterior(log_likelihood(losses_before[:n], self.config, n_values), prior)
                losses_before = losses_before[:n]

        learn = newest[:len(newest) - len(score)] if self.config.holdout else newest
        if self._young is not None and self.t - self._change_at >= len(newest):
            self._young = None  # the window holds only transitions since the change now
        lag = len(newest) - len(learn)
        if created and self.config.adapt_from_change and self._held is not None:
            # Opened after an alarm: fit the new task's transitions, which stay its M step's data
            # until they fill the window.
            since = self._since_change(learn, lag)
            if len(since):
                base[-1], self._young = self._adapt(base[-1], since), len(base) - 1
        if created:
            self.starts.append(base[-1])
        own = {self._young: self._since_change(learn, lag)} if self._young is not None else None
        if len(learn):
            updated, losses_after, new_states = self._m_step(base, probs, losses_before, grads, learn, score, events,
                                                             states, own)
        else:  # holdout early in a trial: every transition is still in the E step's window
            updated, losses_after, new_states = list(base), losses_before.clone(), states
        for _ in range(1, self.config.em_iters if len(learn) else 1):
            # Roll back: redo E with the updated parameters, then M from the pre-update ones.
            probs = posterior(log_likelihood(losses_after, self.config, n_values), prior)
            updated, losses_after, new_states = self._m_step(base, probs, losses_before, grads, learn, score, events,
                                                             states, own)

        self.components = [{k: v.detach() for k, v in p.items()} for p in updated]
        self.states = new_states
        if self.detector is not None and self._held is None and self.detector.last_zero == self.t:
            self._snapshot = self.components[self._watched]  # no change suspected up to this step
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

"""Chinese restaurant process prior over latent tasks (paper Sec. 4.2, the CRP equations).

At time t, with n_i the expected number of past data points of task T_i (the summed posteriors
of steps 1..t-1, so sum_i n_i = t - 1):

    P(T_t = T_i)   = n_i / (t - 1 + α)
    P(T_t = T_new) = α   / (t - 1 + α)

``CRPCounts`` keeps the n_i. By default they accumulate over the whole trial (the paper); with a
window W they count only recent steps, which keeps a new task from becoming ever less likely as
a trial goes on. ``forget="clear"`` clears them every W steps (the original code clears every 20);
``forget="slide"`` sums the posteriors of the last W steps. After a clear the counts hold one
step's posterior, so on the next step a new task's prior α / (1 + α) matches the incumbent's
(α = 1): a proposal that fits a hair better than the incumbent is opened, once per clear, until
the component cap. The sliding window always holds min(t, W) steps of evidence.
"""

from __future__ import annotations

from collections import deque

import torch
from torch import Tensor

from mole_cli.errors import MoleError

#: How a windowed CRP forgets: "clear" every W steps (the original code's), or "slide" over the last W.
CRP_FORGET = ("clear", "slide")


def check_forget(forget: str) -> None:
    """Refuse an unknown forget rule (a one-line MoleError naming the mixture setting)."""
    if forget not in CRP_FORGET:
        raise MoleError(f"unknown crp_forget {forget!r}; valid choices: {', '.join(CRP_FORGET)}")

#: Smallest count (expected data points) an existing component is given in the prior. A component
#: whose posterior underflowed to exactly 0 would otherwise have prior 0 forever and could never
#: be recalled; log(1e-6) ≈ -14 nats is a handicap a clearly better likelihood still overcomes.
COUNT_FLOOR = 1e-6


def crp_prior(counts: Tensor, alpha: float, t: int | None = None) -> Tensor:
    """The CRP prior over the existing components and one new one.

    Shapes: counts (n,) -> (n + 1,), the last entry for a new task. ``t`` is the current time
    step (1-based); by default ``t - 1 = counts.sum()``. The result is normalised to sum to one,
    which changes nothing when the counts sum to t - 1 and keeps it a distribution when they do
    not (windowed counts, a capped or rejected new task).
    """
    if alpha <= 0:
        raise MoleError(f"CRP alpha must be > 0, got {alpha}")
    if counts.ndim != 1 or bool((counts < 0).any()):
        raise MoleError("CRP counts must be a 1-D tensor of non-negative expected counts")
    if t is not None and t < 1:
        raise MoleError(f"CRP time step t must be >= 1, got {t}")
    past = counts.sum() if t is None else torch.as_tensor(float(t - 1), dtype=counts.dtype)
    denom = past + alpha
    prior = torch.cat([counts / denom, (alpha / denom).reshape(1).to(counts.dtype)])
    return prior / prior.sum()


class CRPCounts:
    """The expected counts n_i of the mixture's components, optionally over a reset window.

    ``record(probs)`` adds one step's posterior (a longer ``probs`` appends the components created
    at that step). With ``window=W`` and ``forget="clear"`` the counts are cleared before every
    (W+1)-th record, so they hold between 1 and W steps of posterior mass; with ``forget="slide"``
    they are the sum of the last min(t, W) posteriors.
    """

    def __init__(self, alpha: float, window: int | None = None, forget: str = "clear") -> None:
        if alpha <= 0:
            raise MoleError(f"CRP alpha must be > 0, got {alpha}")
        if window is not None and window < 1:
            raise MoleError(f"CRP count window must be >= 1 step or None (cumulative), got {window}")
        check_forget(forget)
        self.alpha = alpha
        self.window = window
        self.forget = forget
        self.counts = torch.zeros(0, dtype=torch.float64)
        self._steps_since_reset = 0
        self._recent: deque[Tensor] = deque()  # "slide": the last W posteriors, oldest first

    def __len__(self) -> int:
        return int(self.counts.numel())

    def prior(self, include_new: bool = True) -> Tensor:
        """Prior over the existing components (and a new task, last, if ``include_new``).

        Shapes: -> (n + 1,) or (n,). Without the new entry it is renormalised over the existing ones.
        """
        prior = crp_prior(self.counts.clamp_min(COUNT_FLOOR), self.alpha)
        return prior if include_new else prior[:-1] / prior[:-1].sum()

    def record(self, probs: Tensor) -> None:
        """Add one step's posterior. Shapes: probs (m,), m >= the current number of components."""
        probs = probs.detach().to(torch.float64).reshape(-1)
        if probs.numel() < len(self):
            raise MoleError(f"posterior has {probs.numel()} entries for {len(self)} components")
        if self.window is not None and self.forget == "clear" and self._steps_since_reset >= self.window:
            self.counts = torch.zeros_like(self.counts)
            self._steps_since_reset = 0
        grown = torch.zeros(probs.numel(), dtype=torch.float64)
        grown[: len(self)] = self.counts
        self.counts = grown + probs
        self._steps_since_reset += 1
        if self.window is not None and self.forget == "slide":
            self._recent.append(probs)
            if len(self._recent) > self.window:
                old = self._recent.popleft()
                self.counts[: old.numel()] -= old
                self.counts.clamp_(min=0.0)  # float rounding of the running sum

"""A change detector on the planning component's own prediction error (beyond the paper).

MOLe notices a new task only when the new-task proposal (θ* adapted on an older window) beats
every component on the newest window. An incumbent that adapts quickly learns the new task within
a few M steps, before the proposal's window holds only new-task data, and so it takes the new task
over instead of a new component being made. The detector watches for that moment directly.

At every step the newest transition is one no component has learned from yet; the component that
planned predicts it with mean normalised error e_t. The reference μ is an exponential moving
average of all its e_t (leaving out the large ones would bias it low), as it stood at the last
step no change was suspected (S = 0). Page's CUSUM for a rise of the error variance by a factor c
(one Gaussian residual, variance μ against c·μ) accumulates the log-likelihood ratio

    ℓ_t = ½ [ (e_t / μ)(1 − 1/c) − ln c ],      S_t = max(0, S_{t−1} + min(ℓ_t, h/2))

and raises an alarm when S_t ≥ h. The cap h/2 per step means no single outlier raises one. The
change point is estimated, as usual for CUSUM, as the last step with S = 0; in-control errors
above break-even (ℓ > 0) keep S off zero for long stretches, so that estimate is often well
before the change. The alarm's ``onset``, the first of the unbroken run of steps with ℓ > 0 that
ends at the alarm, is a tighter estimate of where the new errors begin. On an alarm the mixture
puts the component that planned then back to its parameters from that step (undoing what it
learned of the new data) and holds it out of the M step for one window, so the E step compares
it, the other components and a proposal adapted on the new data before it can learn them.

The detector knows nothing of models: it sees one error value per step, counted as one residual
even when it averages several values (a state's dimensions are neither independent nor equally
scaled, so their count would overstate the evidence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mole_cli.errors import MoleError

#: Detectors the mixture offers ("none": the paper's mixture, which has none).
DETECTORS = ("none", "cusum")

#: In-control errors averaged into the reference level before the detector tests against it: one
#: error alone is a poor scale (one target's squared error spreads over orders of magnitude).
MIN_REFERENCE = 10


def check_settings(threshold: float, ratio: float, rate: float) -> None:
    """Refuse settings the CUSUM cannot run with (one-line MoleErrors naming the mixture setting)."""
    if not (math.isfinite(threshold) and threshold > 0):
        raise MoleError(f"cusum_threshold must be a finite number > 0, got {threshold}")
    if not (math.isfinite(ratio) and ratio > 1):
        raise MoleError(f"cusum_ratio must be a finite number > 1, got {ratio}")
    if not 0 < rate <= 1:
        raise MoleError(f"cusum_rate must be in (0, 1], got {rate}")


@dataclass
class Alarm:
    """A detected change: it began after step ``since`` (the last step with S = 0), and the
    run of above-break-even errors that raised it at step ``onset``."""

    t: int
    since: int
    statistic: float
    onset: int


class CusumDetector:
    """Page's CUSUM on a variance-inflation log-likelihood ratio of a per-step error.

    ``threshold`` h (nats), ``ratio`` c (> 1, the error inflation tested for), ``rate`` the EMA
    rate of the reference level. ``update(t, error)`` returns an Alarm or None; ``reset()``
    forgets the reference (a new component plans from now on).
    """

    def __init__(self, threshold: float, ratio: float, rate: float) -> None:
        check_settings(threshold, ratio, rate)
        self.threshold, self.ratio, self.rate = threshold, ratio, rate
        self.reset()

    def reset(self) -> None:
        self.level: float | None = None  # running mean, then EMA, of every error
        self.n_level = 0  # errors behind it
        self.reference: float | None = None  # μ: the level at the last S = 0, what the test compares with
        self.statistic = 0.0  # S
        self.last_zero: int | None = None  # last step with S = 0
        self.run_start: int | None = None  # first step of the current run of errors with ℓ > 0

    def llr(self, error: float) -> float:
        """ℓ for one error against the reference μ (0 until it averages MIN_REFERENCE errors)."""
        if self.reference is None or self.reference <= 0 or self.n_level < MIN_REFERENCE:
            return 0.0
        c = self.ratio
        return 0.5 * ((error / self.reference) * (1 - 1 / c) - math.log(c))

    def update(self, t: int, error: float) -> Alarm | None:
        if not math.isfinite(error):
            error = math.inf
        ell = self.llr(error)
        if ell <= 0:
            self.run_start = None
        elif self.run_start is None:
            self.run_start = t
        step = min(ell, self.threshold / 2)
        self.statistic = max(0.0, self.statistic + step)
        if math.isfinite(error):  # every error moves the level (errors above it included, so it is unbiased)
            self.n_level += 1
            w = max(self.rate, 1 / self.n_level)
            self.level = error if self.level is None else (1 - w) * self.level + w * error
        if self.statistic == 0.0:
            # The test compares with the level from before the suspicion began, so a change
            # cannot raise its own bar while it is being tested.
            self.last_zero, self.reference = t, self.level
            return None
        if self.statistic >= self.threshold:
            alarm = Alarm(t=t, since=self.last_zero if self.last_zero is not None else t, statistic=self.statistic,
                          onset=self.run_start if self.run_start is not None else t)
            self.run_start = None
            self.statistic, self.last_zero, self.reference = 0.0, t, self.level
            return alarm
        return None

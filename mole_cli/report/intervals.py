"""Uncertainty for the claims: bootstrap confidence intervals of a mean difference.

Methods compared on one schedule run with the same seeds, and a seed fixes the task noise and
the planner's first draws, so a method's return minus another's is taken per seed (paired) and
the seeds are resampled. With no shared seeds the two samples are resampled independently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Confidence level of every interval in the report.
LEVEL = 0.95
#: Bootstrap resamples; a fixed generator seed makes the report reproducible to the digit.
N_BOOT = 10_000
BOOT_SEED = 0


@dataclass(frozen=True)
class Interval:
    """Mean difference and its bootstrap interval; ``n`` pairs (or the smaller sample)."""

    mean: float
    lo: float
    hi: float
    n: int
    paired: bool

    def excludes_zero_above(self) -> bool:
        """The interval lies entirely above zero: the first quantity is larger."""
        return bool(np.isfinite(self.lo) and self.lo > 0)

    def excludes_zero_below(self) -> bool:
        return bool(np.isfinite(self.hi) and self.hi < 0)

    def text(self, digits: int = 0) -> str:
        if not np.isfinite(self.mean):
            return "nan"
        f = f"{{:.{digits}f}}"
        how = "paired" if self.paired else "unpaired"
        return f"{f.format(self.mean)} [{f.format(self.lo)}, {f.format(self.hi)}] ({how}, n = {self.n})"


def bootstrap_mean(values: np.ndarray, level: float = LEVEL, n_boot: int = N_BOOT,
                   seed: int = BOOT_SEED) -> Interval:
    """Mean of ``values`` with a percentile bootstrap interval. Shapes: values (n,)."""
    values = np.asarray(values, dtype=float)
    n = len(values)
    if n == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0, True)
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, n, size=(n_boot, n))].mean(axis=1)
    tail = (1 - level) / 2
    return Interval(float(values.mean()), float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail)),
                    n, True)


def difference(a: dict[int, float], b: dict[int, float], level: float = LEVEL, n_boot: int = N_BOOT,
               seed: int = BOOT_SEED) -> Interval:
    """mean(a) − mean(b) with a bootstrap interval; ``a`` and ``b`` map seed -> value.

    Paired over the seeds both have when they share at least two; otherwise each sample is
    resampled on its own.
    """
    shared = sorted(set(a) & set(b))
    if len(shared) >= 2:
        return bootstrap_mean(np.array([a[s] - b[s] for s in shared]), level, n_boot, seed)
    x, y = np.array(list(a.values()), dtype=float), np.array(list(b.values()), dtype=float)
    if len(x) == 0 or len(y) == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0, False)
    rng = np.random.default_rng(seed)
    diffs = (x[rng.integers(0, len(x), size=(n_boot, len(x)))].mean(axis=1)
             - y[rng.integers(0, len(y), size=(n_boot, len(y)))].mean(axis=1))
    tail = (1 - level) / 2
    return Interval(float(x.mean() - y.mean()), float(np.quantile(diffs, tail)),
                    float(np.quantile(diffs, 1 - tail)), min(len(x), len(y)), False)

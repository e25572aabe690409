"""Terrain slopes for the half-cheetah (paper §7.1, "Terrain Slopes on Half-Cheetah").

The floor is a 1-D height profile along x, written into a MuJoCo height field. A slopes schedule
lies on the ``x`` axis: each segment is a terrain piece (a ``Task``) covering ``length`` metres of
field. A piece's perturbation is data, applied by one function (``terrain_height``): over a piece
of length L starting at height h₀, at distance u ∈ [0, L] into it,

    h(u) = h₀ + slope·u + bump·(1 − cos(2πu / L)) / 2

so every piece starts at the height the previous one ended (the bump is zero at both ends). Before
the start line (x < 0) the field is a flat run-up at height 0; past the schedule's end it stays flat
at the last height.

Test pieces follow GrBAL's terrains (docs/REFERENCE.md): ``basin`` (0.55 m deep), ``hill`` (0.6 m high),
``gentle`` (rise 1 m per 18 m, ≈3.2°), ``steep`` (4 m per 18 m, ≈12.5°), their down-slopes, and
``flat``. Training terrains are runs of 2 m ramps with small random slopes of either sign.
"""

from __future__ import annotations

import math

import numpy as np

from tasks.base import DEFAULT_TRAIN_STEPS
from tasks.errors import MoleError
from tasks.schedule import Family, Schedule, Segment, Task

# ---- the field grid (one height-field model, rewritten per schedule) ----------------------
FIELD_START = -50.0  # m, x of the field's back edge: a flat run-up behind the start line x = 0
FIELD_LENGTH = 1050.0  # m; 2000 steps × 0.05 s at ~8 m/s is 800 m, so the field ends at x = 1000
SAMPLE_SPACING = 0.25  # m between height samples along x
N_SAMPLES = int(round(FIELD_LENGTH / SAMPLE_SPACING)) + 1  # 4201 samples, both ends included
FIELD_HALF_WIDTH = 3.0  # m, half the field's extent in y (the cheetah is planar at y = 0)
HEIGHT_LIMIT = 25.0  # m; heights must stay within ±HEIGHT_LIMIT (the field's fixed elevation range)
BASE_THICKNESS = 1.0  # m, solid box below the lowest representable height

# ---- test pieces ---------------------------------------------------------------------------
BASIN_DEPTH = 0.55  # m
HILL_HEIGHT = 0.6  # m
GENTLE_SLOPE = 1.0 / 18.0  # rise per metre (≈3.2°)
STEEP_SLOPE = 4.0 / 18.0  # rise per metre (≈12.5°)

# ---- training distribution ---------------------------------------------------------------
TRAIN_RAMP_LENGTH = 2.0  # m per training ramp
TRAIN_SLOPE_RANGE = (0.02, 0.08)  # |rise per metre| ≈ 1.1°–4.6°, sign random (the paper's "low magnitudes")
#: The ``steep`` training set's range: up to the steepest test gradient (a hill's flank, 0.6·π/6 ≈ 0.31,
#: ≈17°), so that the test slopes lie inside the training distribution instead of beyond it.
STEEP_TRAIN_SLOPE_RANGE = (0.02, 0.32)
TRAIN_MAX_HEIGHT = 1.0  # m; a ramp that would leave ±this is turned back (GrBAL's H ≤ 1 m)
TRAIN_FIELD_LENGTH = 400.0  # m of ramps from the start line; past it the field is flat (1000 steps at 8 m/s)


def piece(name: str, slope: float = 0.0, bump: float = 0.0) -> Task:
    """A terrain piece: constant ``slope`` (rise per metre) plus a cosine ``bump`` (m) over it."""
    return Task(name, {"slope": np.asarray(slope, dtype=np.float64), "bump": np.asarray(bump, dtype=np.float64)})


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        piece("flat"),
        piece("basin", bump=-BASIN_DEPTH),
        piece("hill", bump=HILL_HEIGHT),
        piece("gentle", slope=GENTLE_SLOPE),
        piece("gentle-down", slope=-GENTLE_SLOPE),
        piece("steep", slope=STEEP_SLOPE),
        piece("steep-down", slope=-STEEP_SLOPE),
    )
}

#: Test schedules (family "slopes"), lengths in metres; each covers ~1 km and returns to height 0.
SCHEDULES: dict[str, str] = {
    "flat": "flat:1000",
    "basin": "flat:10,(basin:6,flat:14)*49",
    "hill": "flat:10,(hill:6,flat:14)*49",
    "gentle": "flat:10,(gentle:18,flat:6,gentle-down:18,flat:6)*20",
    "steep": "flat:10,(steep:18,flat:6,steep-down:18,flat:6)*20",
    "landscape": "flat:10,(gentle:18,steep:9,flat:5,hill:6,flat:5,steep-down:9,gentle-down:18,basin:6,flat:6)*12",
}


def sample_train(rng: np.random.Generator) -> Schedule:
    """A random training field: from the start line, 2 m ramps of small random slope of either sign."""
    return ramp_field(rng, TRAIN_SLOPE_RANGE)


def sample_train_steep(rng: np.random.Generator) -> Schedule:
    """The ``steep`` training set: the same ramp fields with slopes up to the test terrains' steepest."""
    return ramp_field(rng, STEEP_TRAIN_SLOPE_RANGE)


def ramp_field(rng: np.random.Generator, slope_range: tuple[float, float]) -> Schedule:
    """2 m ramps from the start line, |slope| uniform in ``slope_range``, sign random.

    A ramp whose end would leave ±``TRAIN_MAX_HEIGHT`` takes the other sign, so heights stay bounded.
    """
    n = int(TRAIN_FIELD_LENGTH / TRAIN_RAMP_LENGTH)
    magnitudes = rng.uniform(*slope_range, size=n)
    signs = rng.choice([-1.0, 1.0], size=n)
    segments, height = [], 0.0
    for mag, sign in zip(magnitudes, signs):
        if abs(height + sign * mag * TRAIN_RAMP_LENGTH) > TRAIN_MAX_HEIGHT:
            sign = -sign
        height += sign * mag * TRAIN_RAMP_LENGTH
        segments.append(Segment(piece("train-ramp", slope=sign * mag), TRAIN_RAMP_LENGTH))
    return Schedule("train", "slopes", "x", tuple(segments), DEFAULT_TRAIN_STEPS)


FAMILY = Family(
    "slopes", "x", TASKS, sample_train,
    "height-field terrain along x; trained on gentle random ramps, tested on basins, hills, steep slopes",
    train_sets={"steep": sample_train_steep},
)


def terrain_height(schedule: Schedule, x: float | np.ndarray) -> np.ndarray:
    """Ground height (m) at forward position(s) ``x`` (m from the start line) under ``schedule``.

    Shapes: x (...) -> (...).
    """
    segs = schedule.segments
    starts = np.asarray(schedule.boundaries())
    lengths = np.array([s.length for s in segs])
    slopes = np.array([float(s.task.perturbation["slope"]) for s in segs])
    bumps = np.array([float(s.task.perturbation["bump"]) for s in segs])
    # a flat piece of infinite length rises 0, not inf·0
    rises = np.where(slopes == 0.0, 0.0, slopes * lengths)
    h0 = np.concatenate([[0.0], np.cumsum(rises)[:-1]])
    x = np.asarray(x, dtype=np.float64)
    i = np.clip(np.searchsorted(starts, x, side="right") - 1, 0, len(segs) - 1)
    u = np.clip(x - starts[i], 0.0, lengths[i])
    return h0[i] + slopes[i] * u + bumps[i] * 0.5 * (1.0 - np.cos(2.0 * math.pi * u / lengths[i]))


def sample_xs() -> np.ndarray:
    """Forward position (m) of each height-field sample, back edge to front edge. Shapes: (N_SAMPLES,)."""
    return FIELD_START + SAMPLE_SPACING * np.arange(N_SAMPLES)


def field_profile(schedule: Schedule) -> np.ndarray:
    """Heights (m) at every field sample, checked against the field's elevation range.

    Shapes: -> (N_SAMPLES,).
    """
    heights = terrain_height(schedule, sample_xs())
    lo, hi = float(heights.min()), float(heights.max())
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < -HEIGHT_LIMIT or hi > HEIGHT_LIMIT:
        raise MoleError(
            f"terrain of schedule {schedule.name!r} spans {lo:.1f} m to {hi:.1f} m; the field holds "
            f"heights within ±{HEIGHT_LIMIT:g} m: follow up-slopes with down-slopes"
        )
    return heights

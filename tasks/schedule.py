"""Schedules: a trial's task as a function of time (steps) or of forward position (metres).

A schedule is a list of segments ``task:length``. On the ``time`` axis a length is a number of
control steps; on the ``x`` axis (terrain) it is metres of field along the running direction, since
terrain is a function of position. The string form, used by ``--schedule`` and by every preset, is

    normal:500,sign-negative:500,normal:500          # time axis, lengths in steps
    flat:10,basin:6,flat:14                          # x axis, lengths in metres
    (normal:100,sign-negative:100)*10                # a parenthesised group repeated N times

Task names come from the family (``Family.tasks``). A malformed string raises one ``MoleError``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Callable, Literal, Mapping

import numpy as np

from tasks.errors import MoleError, unknown_choice

Axis = Literal["time", "x"]

#: The name of every family's own training distribution, the paper's.
PAPER_TRAIN_SET = "paper"

#: Trial length (control steps) used when a schedule does not fix one (terrain), as in the paper.
DEFAULT_TRIAL_STEPS = 2000


@dataclass(frozen=True)
class Task:
    """One setting of the world.

    ``perturbation`` is hidden from the agent (an actuator multiplier, a crippled-joint mask, a
    terrain piece); ``command`` is what the reward asks for (e.g. a yaw rate), which the planner
    may see. Values are floats or float arrays, so they can be logged per row.
    """

    name: str
    perturbation: Mapping[str, np.ndarray] = field(default_factory=dict)
    command: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Family:
    """A family of tasks: named test tasks and a sampler for the training distribution.

    ``sample_train(rng)`` returns a whole training schedule (one task per rollout in time
    families, a random field of gentle ramps in the terrain family): the paper's training
    distribution, named ``paper``. ``train_sets`` names alternatives (the terrain family's
    ``steep`` ramps), chosen at meta-training time.
    """

    name: str
    axis: Axis
    tasks: Mapping[str, Task]
    sample_train: Callable[[np.random.Generator], "Schedule"]
    description: str = ""
    train_sets: Mapping[str, Callable[[np.random.Generator], "Schedule"]] = field(default_factory=dict)

    def train_set_names(self) -> list[str]:
        return [PAPER_TRAIN_SET, *self.train_sets]

    def train_sampler(self, name: str = PAPER_TRAIN_SET) -> Callable[[np.random.Generator], "Schedule"]:
        """The sampler of training distribution ``name`` (``paper``: ``sample_train``)."""
        if name == PAPER_TRAIN_SET:
            return self.sample_train
        if name not in self.train_sets:
            raise unknown_choice("training set", name, self.train_set_names(), f" for family {self.name!r}")
        return self.train_sets[name]


@dataclass(frozen=True)
class Segment:
    task: Task
    length: float  # control steps (time axis) or metres (x axis)


@dataclass(frozen=True)
class Schedule:
    name: str
    family: str
    axis: Axis
    segments: tuple[Segment, ...]
    steps: int  # the trial length this schedule asks for, in control steps

    def segment_at(self, t: int, x: float) -> int:
        """Index of the segment in force at control step ``t`` / forward position ``x``.

        On the x axis positions are measured from the field's start (x = 0 at the start line);
        before it the first segment holds, past the end the last one does.
        """
        pos = float(t) if self.axis == "time" else float(x)
        edge = 0.0
        for i, seg in enumerate(self.segments):
            edge += seg.length
            if pos < edge:
                return i
        return len(self.segments) - 1

    def boundaries(self) -> list[float]:
        """Start of each segment along the schedule's axis."""
        starts, edge = [], 0.0
        for seg in self.segments:
            starts.append(edge)
            edge += seg.length
        return starts

    @property
    def task_names(self) -> list[str]:
        return [s.task.name for s in self.segments]


def single_task(task: Task, family: str, axis: Axis = "time", steps: int = DEFAULT_TRIAL_STEPS) -> Schedule:
    """A schedule holding one task for the whole rollout (training rollouts, constant tests)."""
    return Schedule(task.name, family, axis, (Segment(task, math.inf),), steps)


_ITEM = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9_\-]*)\s*:\s*([0-9]+(?:\.[0-9]+)?)\s*$")
_GROUP = re.compile(r"\(([^()]*)\)\s*\*\s*([0-9]+)")
_MAX_SEGMENTS = 100_000
MAX_STEPS = 1_000_000  # the longest trial: 10,000 s at 100 Hz (a bound, so a typo cannot start an endless run)


def _expand_groups(text: str) -> str:
    """Expand ``(a:1,b:2)*3`` into ``a:1,b:2,a:1,b:2,a:1,b:2`` (innermost first)."""
    for _ in range(32):
        m = _GROUP.search(text)
        if m is None:
            break
        count = int(m.group(2))
        if count < 1 or count > _MAX_SEGMENTS:
            raise MoleError(f"schedule repeat count must be between 1 and {_MAX_SEGMENTS}, got {count}")
        inner = m.group(1).strip()
        if not inner:
            raise MoleError("schedule has an empty group '()'")
        if len(inner) * count > 10_000_000:
            raise MoleError("schedule string expands to more than 10 MB; use fewer repeats")
        text = text[: m.start()] + ",".join([inner] * count) + text[m.end() :]
    if "(" in text or ")" in text or "*" in text:
        raise MoleError("schedule has unbalanced parentheses or a stray '*'; form: (name:len,...)*N")
    return text


def parse_schedule(
    text: str,
    family: Family,
    *,
    name: str | None = None,
    steps: int | None = None,
) -> Schedule:
    """Parse the string form against ``family``'s task names.

    Raises ``MoleError`` (one line, naming the valid task names) on any malformed input.
    """
    if not isinstance(text, str) or not text.strip():
        raise MoleError("schedule string is empty; form: name:length[,name:length...]")
    expanded = _expand_groups(text.strip())
    segments: list[Segment] = []
    for raw in expanded.split(","):
        m = _ITEM.match(raw)
        if m is None:
            raise MoleError(
                f"malformed schedule item {raw.strip()!r}; expected name:length, e.g. normal:500 "
                f"(tasks of family {family.name!r}: {', '.join(sorted(family.tasks))})"
            )
        task_name, length = m.group(1), float(m.group(2))
        if task_name not in family.tasks:
            raise MoleError(
                f"unknown task {task_name!r} in schedule for family {family.name!r}; "
                f"valid tasks: {', '.join(sorted(family.tasks))}"
            )
        if not length > 0 or not math.isfinite(length):
            raise MoleError(f"schedule item {raw.strip()!r} must have a positive length")
        if family.axis == "time" and length != int(length):
            raise MoleError(f"schedule item {raw.strip()!r}: time lengths are whole steps")
        segments.append(Segment(family.tasks[task_name], length))
        if len(segments) > _MAX_SEGMENTS:
            raise MoleError(f"schedule has more than {_MAX_SEGMENTS} segments")
    if family.axis == "time" and sum(s.length for s in segments) > MAX_STEPS:
        raise MoleError(f"schedule is {sum(s.length for s in segments):.0f} steps long; at most {MAX_STEPS:,} "
                        "(the longest trial mole runs)")
    if steps is None:
        steps = int(sum(s.length for s in segments)) if family.axis == "time" else DEFAULT_TRIAL_STEPS
    if steps > MAX_STEPS:
        raise MoleError(f"a trial of {steps} steps is too long; at most {MAX_STEPS:,}")
    return Schedule(name or text.strip(), family.name, family.axis, tuple(segments), int(steps))

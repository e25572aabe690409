"""A robot's registration: its spec (env class, families, named schedules), added to ``tasks.base.ENVS``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import gymnasium

from tasks.base import ENVS, PAPER_HEIGHTS, MoleEnv
from tasks.errors import MoleError, unknown_choice
from tasks.schedule import PAPER_TRAIN_SET, Family, Schedule, parse_schedule


@dataclass(frozen=True)
class EnvSpec:
    """A registered robot: its env class, families and named schedules (preset strings)."""

    name: str
    env_class: type[MoleEnv]
    families: Mapping[str, Family]
    #: schedule name -> (family, schedule string)
    schedules: Mapping[str, tuple[str, str]] = field(default_factory=dict)
    description: str = ""
    #: the named schedules of the paper's figures, what ``mole compare`` runs by default
    paper_schedules: tuple[str, ...] = ()

    def family(self, name: str) -> Family:
        if name not in self.families:
            raise unknown_choice("family", name, list(self.families), f" for env {self.name!r}")
        return self.families[name]

    def schedule_family(self, schedule: str, family: str | None = None) -> str:
        """The family a preset or custom schedule belongs to."""
        if schedule in self.schedules:
            fam = self.schedules[schedule][0]
            if family is not None and family != fam:
                raise MoleError(f"schedule {schedule!r} belongs to family {fam!r}, not {family!r}")
            return fam
        if family is not None:
            return self.family(family).name
        if len(self.families) == 1 and ":" in schedule:
            return next(iter(self.families))  # the parser names any bad task
        if ":" not in schedule:
            raise unknown_choice("schedule", schedule, list(self.schedules), f" for env {self.name!r}")
        items = [item.strip() for item in schedule.split(",")]
        if not all(items):
            raise MoleError(f"schedule {schedule!r} has an empty item; form task:steps,task:steps,... "
                            f"(e.g. normal:500,sign-negative:500)")
        names = {item.split(":")[0].strip().strip("()") for item in items}
        for fam_name, fam in self.families.items():
            if names <= set(fam.tasks):
                return fam_name
        raise MoleError(
            f"no family of env {self.name!r} has all tasks in {schedule!r}; families: "
            + "; ".join(f"{n}: {', '.join(sorted(f.tasks))}" for n, f in self.families.items())
        )

    def schedule(self, schedule: str, family: str | None = None, steps: int | None = None) -> Schedule:
        """Resolve a preset name or a custom string into a ``Schedule``."""
        fam = self.family(self.schedule_family(schedule, family))
        if schedule in self.schedules:
            return parse_schedule(self.schedules[schedule][1], fam, name=schedule, steps=steps)
        return parse_schedule(schedule, fam, steps=steps)

    def make(self, family: str, schedule: str | Schedule | None = None, train_set: str = PAPER_TRAIN_SET,
             heights: str = PAPER_HEIGHTS, **kwargs: Any) -> MoleEnv:
        """An env of ``family``; ``train_set`` names the training distribution its resets sample,
        ``heights`` what its observation's heights are measured from (``HEIGHT_REFERENCES``)."""
        env = self.env_class(family=family, schedule=schedule, **kwargs)
        env.use_train_set(train_set)
        env.use_heights(heights)
        return env


def register_env(spec: EnvSpec) -> EnvSpec:
    """Add ``spec`` to ``ENVS`` and register ``mole/<env>-<family>-v0`` with gymnasium."""
    ENVS.add(spec.name, spec)
    for fam in spec.families:
        env_id = f"mole/{spec.name}-{fam}-v0"
        if env_id not in gymnasium.registry:
            # A "module:Class" string, so that gymnasium's EnvSpec serialises (to_json).
            entry_point = f"{spec.env_class.__module__}:{spec.env_class.__qualname__}"
            gymnasium.register(id=env_id, entry_point=entry_point, kwargs={"family": fam})
    return spec

"""Task suites: robots, what changes about them, schedules of those changes, batched rewards.

Importing this package registers every env in ``tasks.base.ENVS`` and with gymnasium
(``gymnasium.make("mole/<env>-<family>-v0", schedule=...)``).
"""

import os

# Headless machines render offscreen; mujoco reads this once, when it is first imported.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from tasks import (  # noqa: E402
    cheetah,  # noqa: F401  (registers the half-cheetah)
    crawler,  # noqa: F401  (registers the six-legged crawler)
    point,  # noqa: F401  (registers the analytic task)
)
from tasks.base import ENVS, MoleEnv
from tasks.schedule import Family, Schedule, Segment, Task, parse_schedule
from tasks.spec import EnvSpec

__all__ = ["ENVS", "EnvSpec", "MoleEnv", "Family", "Schedule", "Segment", "Task", "parse_schedule"]

"""An analytic point mass whose actuation switches between regimes (no MuJoCo).

The whole MOLe loop learns on it in seconds, so tests can assert learning, not just running.
Dynamics (semi-implicit Euler, one step of ``CONTROL_DT``):

    v' = DAMPING · v + CONTROL_DT · GAIN · (M ⊙ a)      M: per-axis actuator multiplier (the task)
    p' = p + CONTROL_DT · v'

Observation (4): x, y (absolute position, m), vx, vy (m/s). Action (2) in [-1, 1]².
Reward: forward progress Δx / dt − 0.05·‖a‖², the same form as the robots.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
from gymnasium import spaces
from torch import Tensor

from tasks.base import MoleEnv, forward_reward
from tasks.errors import MoleError
from tasks.schedule import Family, Task, single_task
from tasks.spec import EnvSpec, register_env

CONTROL_DT = 0.1  # seconds
DAMPING = 0.8  # velocity kept per step
GAIN = 10.0  # m/s² per unit action
CTRL_COST = 0.05
RESET_NOISE = 0.1  # std of initial position and velocity


def _multiplier(name: str, m: tuple[float, float]) -> Task:
    return Task(name, {"action_scale": np.asarray(m, dtype=np.float64)})


TASKS = {
    t.name: t
    for t in (
        _multiplier("normal", (1.0, 1.0)),
        _multiplier("reversed", (-1.0, -1.0)),
        _multiplier("x-reversed", (-1.0, 1.0)),
        _multiplier("weak", (0.3, 0.3)),
    )
}


def _sample_train(rng: np.random.Generator):
    """One axis reversed or scaled per rollout (mirrors the cheetah malfunction family)."""
    scale = np.ones(2)
    axis = int(rng.integers(2))
    scale[axis] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.5)
    return single_task(Task("train", {"action_scale": scale}), "switch")


class PointEnv(MoleEnv):
    metadata = {"render_modes": [], "render_fps": round(1 / CONTROL_DT)}  # analytic: nothing to draw
    env_name = "point"
    obs_names = ("x", "y", "vx", "vy")
    position_columns = ("x", "y")
    CONTROL_DT = CONTROL_DT

    def __init__(self, family: str = "switch", schedule=None, max_steps: int | None = None,
                 render_mode: str | None = None, control_dt: float | None = None) -> None:
        super().__init__(family, schedule, max_steps, render_mode)
        if control_dt is not None and control_dt != CONTROL_DT:
            raise MoleError(f"the point task runs at a fixed control step of {CONTROL_DT} s, not {control_dt}")
        self.observation_space = spaces.Box(-np.inf, np.inf, (4,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float64)
        self.dt = CONTROL_DT
        self._state = np.zeros(4)
        self._scale = np.ones(2)

    def _reset_state(self, rng: np.random.Generator) -> None:
        self._state = rng.normal(0.0, RESET_NOISE, size=4)

    def _apply_task(self, task: Task) -> None:
        self._scale = np.asarray(task.perturbation["action_scale"], dtype=np.float64)

    def _simulate(self, action: np.ndarray) -> None:
        pos, vel = self._state[:2], self._state[2:]
        vel = DAMPING * vel + CONTROL_DT * GAIN * (self._scale * action)
        self._state = np.concatenate([pos + CONTROL_DT * vel, vel])

    def _observe(self) -> np.ndarray:
        return self._state.copy()

    def forward_position(self) -> float:
        return float(self._state[0])

    def reward(self, obs: Tensor, action: Tensor, next_obs: Tensor, command: Mapping[str, float]) -> Tensor:
        return forward_reward(obs, action, next_obs, x_col=0, dt=CONTROL_DT, ctrl_cost=CTRL_COST)


#: The analytic family: one axis reversed or scaled per training rollout.
SWITCH = Family("switch", "time", TASKS, _sample_train, "point mass; one axis reversed or scaled per training rollout")
SCHEDULES = {name: ("switch", text) for name, text in (
    ("normal", "normal:200"),
    ("reversed", "reversed:200"),
    ("sign-negative", "reversed:200"),
    ("aba", "normal:100,reversed:100,normal:100"),
    ("alternate500", "(normal:500,reversed:500)*2"),
    ("alternate100", "(normal:100,reversed:100)*10"),
)}
SPEC = register_env(EnvSpec(name="point", env_class=PointEnv, families={"switch": SWITCH}, schedules=SCHEDULES,
                            paper_schedules=("sign-negative", "alternate500"),
                            description="analytic point mass with switching actuation (tests, seconds to learn)"))

"""The environment base: a seeded ``gymnasium.Env`` whose task follows a schedule.

A robot module subclasses ``MoleEnv`` (or ``MujocoEnv``), supplies its observation, its
perturbation function and its families, and registers an ``EnvSpec`` in ``ENVS``. The trial loop
and the learners see only observations, actions, the batched reward function and ``info``:
``info["task"]`` (true label, never shown to a method), ``info["segment"]``, ``info["x"]``
(forward position) and ``info["command"]`` (what the reward asks for).
"""

from __future__ import annotations

import math
from typing import Any, Callable, ClassVar, Mapping

import gymnasium
import numpy as np
import torch
from torch import Tensor

from tasks.errors import MoleError, unknown_choice
from tasks.registry import Registry
from tasks.schedule import PAPER_TRAIN_SET, Family, Schedule, Task

#: reward(obs, action, next_obs, command) -> reward, batched over any leading dims.
#: Shapes: obs (..., S), action (..., A), next_obs (..., S) -> (...).
RewardFn = Callable[[Tensor, Tensor, Tensor, Mapping[str, float]], Tensor]

#: Rollout length for training-distribution rollouts when none is given (control steps).
DEFAULT_TRAIN_STEPS = 1000

#: What the planner maximises. ``shaped``: the task's reward minus its shaping term (posture,
#: heading), the default; ``paper``: the bare reward the paper plans on. Trials always *report*
#: the bare reward, so returns stay comparable with the paper whichever score planned.
SCORES = ("shaped", "paper")
DEFAULT_SCORE = "shaped"

#: What the observation's heights are measured from. ``world``: the simulator's z, as the original
#: codes observe qpos (the paper's); ``ground``: the ground under the torso, so that a robot on a
#: slope sees the heights it would on the flat (the terrain models plan up slopes only with it:
#: docs/results/locomotion.md). The two are the same on flat ground.
HEIGHT_REFERENCES = ("world", "ground")
PAPER_HEIGHTS = "world"


class MoleEnv(gymnasium.Env):
    """Base for every mole task. Subclasses implement the ``_`` hooks below.

    ``schedule=None`` means: at every reset draw a training schedule from the family's
    training distribution with this env's seeded generator.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 100}
    env_name: ClassVar[str] = ""
    #: control timestep, seconds (each robot sets its own; recorded in every model and run)
    CONTROL_DT: ClassVar[float] = 0.01
    #: One name per observation column.
    obs_names: ClassVar[tuple[str, ...]] = ()
    #: Absolute positions the dynamics cannot depend on: never a network input.
    position_columns: ClassVar[tuple[str, ...]] = ()
    #: Columns that are constant by construction (e.g. com_y of a planar robot): kept for
    #: fidelity to the original observation, never a network input.
    constant_columns: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def upright(cls, obs: np.ndarray) -> np.ndarray:
        """Which observations show the robot on its feet, not flipped over (trial reports).

        Shapes: obs (..., S) -> bool (...). A robot that cannot fall is always upright.
        """
        return np.ones(np.shape(obs)[:-1], dtype=bool)

    def __init__(
        self,
        family: str,
        schedule: str | Schedule | None = None,
        max_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        spec = ENVS[self.env_name]
        self.family: Family = spec.family(family)
        self.train_set = PAPER_TRAIN_SET  # which of the family's training distributions resets sample
        self.heights = PAPER_HEIGHTS  # what the observation's heights are measured from (HEIGHT_REFERENCES)
        self.fixed_schedule: Schedule | None = (
            spec.schedule(schedule, family=family) if isinstance(schedule, str) else schedule
        )
        if self.fixed_schedule is not None and self.fixed_schedule.family != self.family.name:
            raise MoleError(
                f"schedule {self.fixed_schedule.name!r} belongs to family {self.fixed_schedule.family!r}, "
                f"not {self.family.name!r}"
            )
        if max_steps is None:
            max_steps = self.fixed_schedule.steps if self.fixed_schedule else DEFAULT_TRAIN_STEPS
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        self.schedule: Schedule | None = None
        self.task: Task | None = None
        self._segment = -1
        self._t = 0
        self._warmup = 0
        self._obs: np.ndarray | None = None

    def _build(self, schedule: Schedule) -> None:
        """Rebuild the world for a new schedule (terrain); default: nothing to rebuild."""

    def _reset_state(self, rng: np.random.Generator) -> None:
        raise NotImplementedError

    @property
    def action_names(self) -> tuple[str, ...]:
        """One name per action dimension."""
        return tuple(f"a{i}" for i in range(self.action_space.shape[0]))

    def action_family(self) -> Any:
        """The gait family (``planning.gait.ActionFamily``) the ``gait`` planner searches; None: none."""
        return None

    def apply_task(self, task: Task) -> None:
        """Make ``task``'s perturbation act on the simulator from now on, outside a schedule (e.g.
        to give ``mujoco.rollout`` a model that carries it); the schedule resumes at the next switch."""
        self._apply_task(task)

    def _apply_task(self, task: Task) -> None:
        """Make ``task``'s perturbation act from now on."""
        raise NotImplementedError

    def _simulate(self, action: np.ndarray) -> None:
        """Advance one control step with the (clipped, unperturbed) action."""
        raise NotImplementedError

    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    def forward_position(self) -> float:
        """Forward position (metres) used for spatial schedules and logs."""
        raise NotImplementedError

    def reward(self, obs: Tensor, action: Tensor, next_obs: Tensor, command: Mapping[str, float]) -> Tensor:
        """The task's batched reward (a ``RewardFn``), shared by the simulator and the planner.

        Shapes: obs (..., S), action (..., A), next_obs (..., S) -> (...).
        """
        raise NotImplementedError

    def shaping(self, obs: Tensor, action: Tensor, next_obs: Tensor, command: Mapping[str, float]) -> Tensor:
        """Per-step penalty the ``shaped`` planner score subtracts from the reward (default: none).

        Shapes: obs (..., S), action (..., A), next_obs (..., S) -> (...).
        """
        return torch.zeros(next_obs.shape[:-1], dtype=next_obs.dtype, device=next_obs.device)

    def score(self, obs: Tensor, action: Tensor, next_obs: Tensor, command: Mapping[str, float],
              score: str = DEFAULT_SCORE) -> Tensor:
        """The planner's per-step objective: ``reward`` for ``paper``, ``reward − shaping`` for ``shaped``.

        Shapes: obs (..., S), action (..., A), next_obs (..., S) -> (...).
        """
        check_score(score)
        r = self.reward(obs, action, next_obs, command)
        return r if score == "paper" else r - self.shaping(obs, action, next_obs, command)

    def score_fn(self, score: str = DEFAULT_SCORE):
        """``(obs, action, next_obs) -> score`` under the task in force now (what MPC calls)."""
        check_score(score)
        command = self.current_command()
        return lambda o, a, n: self.score(o, a, n, command, score)

    def use_train_set(self, name: str) -> None:
        """Sample training schedules from the family's training distribution ``name`` (``paper``: its own)."""
        self.family.train_sampler(name)  # refuses an unknown name now, not at the first reset
        self.train_set = name

    def use_heights(self, name: str) -> None:
        """Measure the observation's heights from ``name`` (``HEIGHT_REFERENCES``) from now on."""
        self.heights = check_heights(name)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        schedule = self.fixed_schedule or self.family.train_sampler(self.train_set)(self.np_random)
        if schedule is not self.schedule:
            self._build(schedule)
        self.schedule = schedule
        self._t = 0
        # Steps before the schedule's clock starts (a trial's warm-up runs in its first task).
        self._warmup = int((options or {}).get("warmup_steps", 0))
        self._segment = -1
        self._reset_state(self.np_random)
        self._enter_segment()
        self._obs = self._observe()
        return self._obs.copy(), self._info()

    def step(self, action):
        if self._obs is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        self._enter_segment()
        info = self._info()  # task in force during this transition
        obs = self._obs
        self._simulate(action)
        next_obs = self._observe()
        reward = float(
            self.reward(torch.as_tensor(obs), torch.as_tensor(action), torch.as_tensor(next_obs), self.task.command)
        )
        self._t += 1
        self._obs = next_obs
        info["x_next"] = self.forward_position()
        truncated = self._t >= self.max_steps
        return next_obs.copy(), reward, False, truncated, info

    def render(self):
        raise NotImplementedError(f"{type(self).__name__} does not render")

    @property
    def t(self) -> int:
        return self._t

    def current_command(self) -> Mapping[str, float]:
        return dict(self.task.command) if self.task else {}

    def _enter_segment(self) -> None:
        seg = self.schedule.segment_at(max(0, self._t - self._warmup), self.schedule_position())
        if seg != self._segment:
            self._segment = seg
            self.task = self.schedule.segments[seg].task
            self._apply_task(self.task)

    def schedule_position(self) -> float:
        """Position along a spatial schedule's axis (metres from the field start)."""
        return self.forward_position()

    def _info(self) -> dict[str, Any]:
        return {
            "task": self.task.name,
            "segment": self._segment,
            "x": self.forward_position(),
            "command": dict(self.task.command),
            "t": self._t - self._warmup,
        }


class MujocoEnv(MoleEnv):
    """A ``MoleEnv`` backed by a compiled ``mujoco.MjModel``; the subclass builds the model."""

    def __init__(self, family: str, schedule: str | Schedule | None = None, max_steps: int | None = None,
                 render_mode: str | None = None, control_dt: float | None = None,
                 width: int = 320, height: int = 240, camera: int | str | None = None) -> None:
        super().__init__(family, schedule, max_steps, render_mode)
        self.control_dt = float(control_dt if control_dt is not None else self.CONTROL_DT)
        if width < 1 or height < 1:
            raise MoleError(f"render size must be positive, got {width} x {height}")
        self.render_size = (int(height), int(width))
        self.render_camera = camera  # None: the robot's own tracking camera
        self._renderer = None
        self.model = None
        self.data = None

    def _set_model(self, model) -> None:
        import mujoco

        self.model = model
        self.data = mujoco.MjData(model)
        self.frame_skip = max(1, int(round(self.control_dt / model.opt.timestep)))
        if not math.isclose(self.frame_skip * model.opt.timestep, self.control_dt, rel_tol=1e-6):
            raise MoleError(
                f"control_dt {self.control_dt} s is not a multiple of the physics timestep "
                f"{model.opt.timestep} s"
            )
        self._renderer = None

    @property
    def dt(self) -> float:
        return self.control_dt

    def _step_physics(self, ctrl: np.ndarray) -> None:
        import mujoco

        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        # mj_step leaves positions-dependent quantities (xipos, subtree_com) at the last substep's
        # start; at frame skip 1 that is a whole control step stale. Observations need the new state.
        mujoco.mj_forward(self.model, self.data)

    def ctrl(self, action: np.ndarray) -> np.ndarray:
        """Actuator controls the current task makes of ``action``. Shapes: (..., A) -> (..., A)."""
        raise NotImplementedError

    def _simulate(self, action: np.ndarray) -> None:
        self._step_physics(self.ctrl(action))

    def _observe(self) -> np.ndarray:
        return self.observe_states(self.data.qpos, self.data.qvel, self.data.sensordata)

    @property
    def action_names(self) -> tuple[str, ...]:
        """The actuators' names, in action order."""
        return tuple(self.model.actuator(i).name or f"a{i}" for i in range(self.model.nu))

    def show_state(self, obs: np.ndarray, task: Task | None = None) -> np.ndarray:
        """Put the simulator in the state ``obs`` records (qpos, then qvel, first) under ``task``'s
        perturbation and colours: a recorded trial replays without simulating; returns its observation."""
        import mujoco

        if task is not None:
            self._apply_task(task)
        self.data.qpos[:], self.data.qvel[:] = self.physics_of(obs)
        mujoco.mj_forward(self.model, self.data)
        self._obs = self._observe()
        return self._obs.copy()

    def physics_of(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) of the state ``obs`` records: its first nq and next nv columns."""
        nq, nv = self.model.nq, self.model.nv
        return obs[:nq], obs[nq:nq + nv]

    def render(self):
        if self.render_mode != "rgb_array":
            raise MoleError("render() needs render_mode='rgb_array' (set MUJOCO_GL=egl when headless)")
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, *self.render_size)
        camera = self._camera() if self.render_camera is None else self.render_camera
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()

    def _camera(self) -> int | str:
        return -1

    def observe_states(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """Observations of a batch of simulator states (what ``_observe`` returns for one).

        Shapes: qpos (..., nq), qvel (..., nv), sensordata (..., nsensordata) -> (..., S).
        """
        raise NotImplementedError

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


#: Every registered robot: name -> ``tasks.spec.EnvSpec`` (``tasks.spec.register_env`` adds them).
ENVS: Registry = Registry("env")


def check_score(score: str) -> str:
    """``score`` if it names a planner score, else a one-line MoleError listing the choices."""
    if score not in SCORES:
        raise unknown_choice("score", score, list(SCORES))
    return score


def check_heights(name: str) -> str:
    """``name`` if it names a height reference, else a one-line MoleError listing the choices."""
    if name not in HEIGHT_REFERENCES:
        raise unknown_choice("height reference", name, list(HEIGHT_REFERENCES))
    return name


def forward_reward(
    obs: Tensor, action: Tensor, next_obs: Tensor, *, x_col: int, dt: float, ctrl_cost: float
) -> Tensor:
    """Forward progress minus control cost: Δx / dt − c·‖a‖².

    Shapes: obs (..., S), action (..., A), next_obs (..., S) -> (...).
    """
    return (next_obs[..., x_col] - obs[..., x_col]) / dt - ctrl_cost * (action * action).sum(-1)

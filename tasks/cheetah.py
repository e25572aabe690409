"""The half-cheetah with motor malfunctions and terrain slopes (paper §7.1 and §7.2).

The robot is MuJoCo's standard half-cheetah: the ``half_cheetah.xml`` that gymnasium ships, loaded
and edited with ``mujoco.MjSpec`` at run time. Two families of change:

* ``malfunction`` (time axis): each actuator's command is multiplied by a per-actuator factor
  before clipping, ``ctrl = clip(m ⊙ a, −1, 1)`` (perturbation key ``action_scale``, shape (6,)).
  Training rollouts have one random actuator reversed or scaled.
* ``slopes`` (x axis): the floor plane becomes a height field whose profile follows the schedule's
  terrain pieces (``tasks.terrain``). One model with a fixed-size field is built per env; a new
  schedule only rewrites ``model.hfield_data``.

Observation (21 columns, as in MOLe; ``obs_names``):

    0  rootx    torso x (m, absolute: never a network input)
    1  rootz    torso z offset from the start height 0.7 m (m; from the ground under the torso
                with ``heights="ground"``, see below)
    2  rooty    torso pitch (rad)
    3  bthigh   4 bshin   5 bfoot      back-leg joint angles (rad)
    6  fthigh   7 fshin   8 ffoot      front-leg joint angles (rad)
    9  v_rootx  10 v_rootz             torso linear velocity (m/s)
    11 v_rooty                         pitch rate (rad/s)
    12–17 v_bthigh … v_ffoot           joint angular velocities (rad/s)
    18 com_x    whole-robot centre of mass x (m, absolute: never a network input)
    19 com_y    whole-robot centre of mass y (m; identically 0, the model is planar)
    20 com_z    whole-robot centre of mass z (m; likewise)

Heights (``use_heights``, ``tasks.base.HEIGHT_REFERENCES``): ``world`` observes the simulator's z
(the original codes' qpos); ``ground`` subtracts the terrain's height under the torso from
``rootz`` and ``com_z``, so that on a slope the robot sees the heights of the flat. On the plane
(the malfunction family) the two are the same.

The centre of mass is the whole robot's (``subtree_com`` of the root body, as the original codes'
``get_body_com`` read it), not the torso body's own: the torso's swings relative to the legs
are not locomotion, and under random actions the two per-step Δx correlate only 0.63.

Action (6): bthigh, bshin, bfoot, fthigh, fshin, ffoot torques in [−1, 1] (gears 120/90/60/120/60/30).
Control runs at ``CONTROL_DT`` (see its comment; ``control_dt=`` reaches other rates, e.g. the
earlier 0.05 s).
Reward (reported): Δ(com_x) / dt − ``CTRL_COST``·‖a‖² (GrBAL's planner reward).
Planner score ``shaped`` (the default): the reward minus ``POSTURE_WEIGHT``·(1 − cos pitch) per
step, so that running on its back is no longer a good plan; ``paper`` plans on the bare reward.
"""

from __future__ import annotations

import os
import warnings
from typing import Any, Mapping

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces
from torch import Tensor

from tasks import terrain
from tasks.base import DEFAULT_TRAIN_STEPS, MujocoEnv, forward_reward
from tasks.schedule import Family, Schedule, Task, single_task
from tasks.spec import EnvSpec, register_env

ASSET = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", "half_cheetah.xml")

CONTROL_DT = 0.01  # seconds: one physics step of the asset's 0.01 s, 100 Hz as the original codes (measured choice: docs/results/locomotion.md)
#: GrBAL's planner control cost; MOLe's malfunction cheetah used none (0.0).
CTRL_COST = 0.05  # reward per unit squared action
#: Posture term of the ``shaped`` planner score, per step: the oracle planner stays upright on
#: 100% of steps with it (38% at 20 Hz without).
POSTURE_WEIGHT = 5.0  # 1 kept the true-simulator planner upright, not a learned model: CEM found the plain model's flips (docs/results/locomotion.md)
QPOS_NOISE = 0.01  # std of the reset noise on qpos (m, rad)
QVEL_NOISE = 0.1  # std of the reset noise on qvel (m/s, rad/s)
VIEW_EXTENT = 8.0  # m, scene size for rendering (clip planes, light), as the plane model has

ACTUATORS = ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
JOINTS = ("rootx", "rootz", "rooty") + ACTUATORS
OBS_NAMES = JOINTS + tuple(f"v_{j}" for j in JOINTS) + ("com_x", "com_y", "com_z")
COM_X = OBS_NAMES.index("com_x")
ROOT_X, ROOT_Z = OBS_NAMES.index("rootx"), OBS_NAMES.index("rootz")
HEIGHT_COLUMNS = [ROOT_Z, OBS_NAMES.index("com_z")]  # measured from the ground with heights="ground"
PITCH = OBS_NAMES.index("rooty")

# ---- malfunction family ----------------------------------------------------------------
MAGNITUDE_RANGE = (0.05, 2.0)  # per-actuator factor range for scaled malfunctions
RANDOM_MAGNITUDES_SEED = 2019  # seed of the fixed `random-magnitudes` test vector


def _multiplier(name: str, m) -> Task:
    return Task(name, {"action_scale": np.asarray(m, dtype=np.float64)})


MALFUNCTIONS: dict[str, Task] = {
    t.name: t
    for t in (
        _multiplier("normal", [1.0] * 6),
        _multiplier("sign-negative", [-1.0] * 6),
        _multiplier("back-leg-reversed", [-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]),
        _multiplier("front-leg-reversed", [1.0, 1.0, 1.0, -1.0, -1.0, -1.0]),
        _multiplier(
            "random-magnitudes", np.random.default_rng(RANDOM_MAGNITUDES_SEED).uniform(*MAGNITUDE_RANGE, size=6)
        ),
    )
}


def _sample_malfunction(rng: np.random.Generator) -> Schedule:
    """One random actuator reversed (half the rollouts) or scaled by U(0.05, 2) for a whole rollout."""
    scale = np.ones(len(ACTUATORS))
    j = int(rng.integers(len(ACTUATORS)))
    scale[j] = -1.0 if rng.random() < 0.5 else rng.uniform(*MAGNITUDE_RANGE)
    return single_task(Task("train", {"action_scale": scale}), "malfunction", steps=DEFAULT_TRAIN_STEPS)


MALFUNCTION = Family(
    "malfunction", "time", MALFUNCTIONS, _sample_malfunction,
    "actuator polarity/magnitude changes; trained on one actuator reversed or scaled per rollout",
)


# ---- the model -------------------------------------------------------------------------
def build_model(height_field: bool) -> mujoco.MjModel:
    """Compile the half-cheetah; with ``height_field`` the floor plane becomes a flat height field."""
    spec = mujoco.MjSpec.from_file(ASSET)
    if height_field:
        field = spec.add_hfield()
        field.name = "terrain"
        field.nrow, field.ncol = 2, terrain.N_SAMPLES  # rows along y (identical), columns along x
        field.size = [terrain.FIELD_LENGTH / 2, terrain.FIELD_HALF_WIDTH, 2 * terrain.HEIGHT_LIMIT,
                      terrain.BASE_THICKNESS]
        field.userdata = [0.5] * (2 * terrain.N_SAMPLES)  # height 0 everywhere until a schedule is written
        floor = spec.geom("floor")
        floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
        floor.hfieldname = "terrain"
        # the field's normalised height 0 sits at −HEIGHT_LIMIT, so world height = data·range − limit
        floor.pos = [terrain.FIELD_START + terrain.FIELD_LENGTH / 2, 0.0, -terrain.HEIGHT_LIMIT]
        # the plane's 60×60 checker would be stretched over 1 km; one check per ~2 m instead
        spec.material("MatPlane").texrepeat = [terrain.FIELD_LENGTH / 2, terrain.FIELD_HALF_WIDTH]
        # the compiler would size the scene by the 1 km field, pushing the near clip plane 10 m out
        spec.stat.extent = VIEW_EXTENT
        spec.stat.center = [0.0, 0.0, 0.0]
    # The whole robot's centre of mass (the torso is the root body), read by observations and rollouts.
    spec.add_sensor(name="com", type=mujoco.mjtSensor.mjSENS_SUBTREECOM, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="torso")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*settotalmass.*")  # the shipped asset's attribute
        return spec.compile()


class CheetahEnv(MujocoEnv):
    env_name = "cheetah"
    obs_names = OBS_NAMES
    position_columns = ("rootx", "com_x")
    #: Columns constant by construction (the model is planar), kept for MOLe's 21-column layout.
    constant_columns = ("com_y",)

    @classmethod
    def upright(cls, obs: np.ndarray) -> np.ndarray:
        # Torso pitch within ±90° of level (rooty is unwrapped: a full spin adds 2π).
        return np.cos(np.asarray(obs)[..., OBS_NAMES.index("rooty")]) > 0.0

    CONTROL_DT = CONTROL_DT

    def __init__(self, family: str = "malfunction", schedule: str | Schedule | None = None,
                 max_steps: int | None = None, render_mode: str | None = None,
                 control_dt: float | None = None, **render: Any) -> None:
        super().__init__(family, schedule, max_steps, render_mode, control_dt, **render)
        self._terrain = self.family.axis == "x"
        self._set_model(build_model(height_field=self._terrain))
        self._torso = self.model.body("torso").id
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float64)
        low, high = self.model.actuator_ctrlrange.T
        self.action_space = spaces.Box(low.copy(), high.copy(), dtype=np.float64)
        self._action_scale = np.ones(len(ACTUATORS))

    def _build(self, schedule: Schedule) -> None:
        if not self._terrain:
            return
        heights = terrain.field_profile(schedule)
        normalised = (heights + terrain.HEIGHT_LIMIT) / (2 * terrain.HEIGHT_LIMIT)
        self.model.hfield_data.reshape(2, terrain.N_SAMPLES)[:] = normalised
        if self._renderer is not None:  # its GPU copy of the field is stale; rebuilt on next render
            self._renderer.close()
            self._renderer = None

    def _reset_state(self, rng: np.random.Generator) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.model.qpos0 + rng.normal(0.0, QPOS_NOISE, self.model.nq)
        self.data.qvel[:] = rng.normal(0.0, QVEL_NOISE, self.model.nv)
        mujoco.mj_forward(self.model, self.data)

    def _apply_task(self, task: Task) -> None:
        self._action_scale = np.asarray(task.perturbation.get("action_scale", np.ones(len(ACTUATORS))))

    def ctrl(self, action: np.ndarray) -> np.ndarray:
        """Motor commands the current task makes of ``action``: malfunction multipliers, then the
        actuators' [-1, 1] range. Shapes: (..., 6) -> (..., 6)."""
        return np.clip(self._action_scale * action, -1.0, 1.0)

    def observe_states(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """Observations of a batch of states; ``sensordata`` is the torso subtree's (the whole
        robot's) centre of mass. Shapes: (..., 9), (..., 9), (..., 3) -> (..., 21)."""
        obs = np.concatenate([qpos, qvel, sensordata[..., :3]], axis=-1)
        if self.heights == "ground" and self._terrain:
            obs[..., HEIGHT_COLUMNS] -= self.height_at(obs[..., ROOT_X])[..., None]
        return obs

    def physics_of(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qpos, qvel = super().physics_of(obs)
        if self.heights == "ground" and self._terrain:
            qpos = qpos.copy()
            qpos[ROOT_Z] += self.height_at(qpos[ROOT_X])
        return qpos, qvel

    def forward_position(self) -> float:
        return float(self.data.qpos[0])

    def height_at(self, x: float | np.ndarray) -> np.ndarray:
        """Ground height (m) at forward position ``x`` under the current schedule (0 on the plane)."""
        if not self._terrain:
            return np.zeros_like(np.asarray(x, dtype=np.float64))
        return terrain.terrain_height(self.schedule, x)

    def reward(self, obs: Tensor, action: Tensor, next_obs: Tensor, command: Mapping[str, float]) -> Tensor:
        """Δ(com_x) / dt − CTRL_COST·‖a‖².

        Shapes: obs (..., 21), action (..., 6), next_obs (..., 21) -> (...).
        """
        return forward_reward(obs, action, next_obs, x_col=COM_X, dt=self.control_dt, ctrl_cost=CTRL_COST)

    def shaping(self, obs: Tensor, action: Tensor, next_obs: Tensor, command: Mapping[str, float]) -> Tensor:
        """POSTURE_WEIGHT·(1 − cos pitch) of the next state: 0 level, 2·weight on its back.

        Shapes: obs (..., 21), action (..., 6), next_obs (..., 21) -> (...).
        """
        return POSTURE_WEIGHT * (1.0 - next_obs[..., PITCH].cos())

    def _camera(self) -> str:
        return "track"  # the asset's camera that follows the centre of mass


_MALFUNCTION_SCHEDULES = {name: f"{name}:2000" for name in MALFUNCTIONS}
_MALFUNCTION_SCHEDULES["alternate500"] = "(normal:500,sign-negative:500)*2"
_MALFUNCTION_SCHEDULES["alternate100"] = "(normal:100,sign-negative:100)*10"

SPEC = register_env(
    EnvSpec(
        name="cheetah",
        env_class=CheetahEnv,
        families={"malfunction": MALFUNCTION, "slopes": terrain.FAMILY},
        schedules={
            **{name: ("malfunction", text) for name, text in _MALFUNCTION_SCHEDULES.items()},
            **{name: ("slopes", text) for name, text in terrain.SCHEDULES.items()},
        },
        description="MuJoCo half-cheetah: motor malfunctions (time) and terrain slopes (x)",
        paper_schedules=("sign-negative", "alternate500", "alternate100",  # Fig. 7, 8
                         "basin", "hill", "steep", "landscape"),  # Fig. 5, 6
    )
)

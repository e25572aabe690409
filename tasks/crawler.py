"""A six-legged crawler whose joints get crippled (paper Sec. 5, "Crippling of End Effectors on
Six-Legged Crawler"; S in R^50, A in R^12).

The authors never published their crawler, so this one is ours, built with ``mujoco.MjSpec``: a
flat ellipsoid torso (0.5 m long) with three legs per side at the front, middle and rear. Each leg
has a hip that swings it forward/back about the vertical axis and a knee that lifts the lower leg;
signs are mirrored per side so that, on every leg, +1 on the hip swings the foot forward and +1 on
the knee lifts it. Actuators are position servos, in the order of ``JOINT_NAMES`` (leg by leg:
hip, knee): ctrl a in [-1, 1] sets the target angle ``centre + half_range · a`` inside the joint's
range, and the joint gets the torque ``SERVO_KP · (target − angle)`` clamped to ±``GEAR`` N·m.

Why servos and not the torque motors the paper's description suggests: with torque motors a hip
reached its limit in 0.09 s at full command and joints sat at a limit on 16-65% of steps, so the
dynamics were mostly contact with joint limits and a 3x500 network predicted no better than a
linear model. Servos at kp 10 cut limit contact from 38% to 6% of random-action steps and the
held-out error of a 3x256 model from 0.45 to 0.31 (``docs/results/crawler-actuators.txt``).
The paper's S in R^50, A in R^12, six legs and crippled joints are kept.

Cripple family (axis ``time``): a crippled joint ignores its command and its servo holds the
joint's centre angle (a locked motor, "unable to apply actuator commands" in the paper's words),
``mask`` in {0, 1}^12 (task perturbation ``joint_mask``); the bodies it moves are drawn red. A limp
joint (no torque at all) made the ``crippled`` test task a trap: the robot sagged onto its torso
within 1.5 s and even the true-simulator gait planner stayed there (``docs/results/locomotion.md``,
ninth round); with the joints locked it walks on at 0.55 m/s.
Training: per rollout, k ~ U{0, 1, 2, 3} joints chosen uniformly at random are crippled, heading
command 0 (the paper trains on random crippled joints only). Test tasks:
  normal          nothing crippled, heading 0
  crippled        ``CRIPPLED_JOINTS``: both joints of the right-middle leg and the left-rear hip
  turn            nothing crippled, heading +π/2 (walk toward +y)
  crippled-turn   ``CRIPPLED_JOINTS`` with heading +π/2

Observation (50 columns, ``CrawlerEnv.obs_names``):
  0-2    root_x, root_y, root_z         torso position (m, world)
  3-6    quat_w, quat_x, quat_y, quat_z torso orientation
  7-18   <leg>_hip_pos, <leg>_knee_pos  joint angles (rad), legs LF LM LR RF RM RR
  19-21  root_vx, root_vy, root_vz      torso linear velocity (m/s, world)
  22-24  root_wx, root_wy, root_wz      torso angular velocity (rad/s, torso frame)
  25-36  <leg>_hip_vel, <leg>_knee_vel  joint velocities (rad/s)
  37-39  com_x, com_y, com_z            whole-robot centre of mass (m, world)
  40-42  com_vx, com_vy, com_vz         centre-of-mass velocity (m/s, world)
  43     up_z                           world z of the torso's up axis (1 upright, <0 flipped)
  44     forward_z, 45 left_z           world z of the torso's forward / left axis (pitch, roll)
  46-47  yaw_sin, yaw_cos               torso heading in the ground plane
  48-49  vel_forward, vel_left          torso velocity along its own forward / left axis (m/s)
``position_columns`` (root_x, root_y, com_x, com_y) are absolute and never a network input.

Reward (batched torch, shared by simulator and planner), with heading h from the command
(default 0, which makes it exactly the plain forward reward Δcom_x / dt − c‖a‖²):

    r = (Δcom_x · cos h + Δcom_y · sin h) / dt − CTRL_COST · ‖a‖²

Planner score ``shaped`` (default) subtracts, per step, ``HEADING_WEIGHT``·(1 − cos(yaw + τ·ω_z − h))
+ ``UPRIGHT_WEIGHT``·(1 − up_z), τ = ``HEADING_LOOKAHEAD``: a 0.1 s lookahead of progress alone has
no reason to turn back towards its heading, and within 0.1 s the yaw barely moves while its rate
does (with the bare yaw the fast CEM gait faced within 45° of its heading on 24-64% of 1000 steps).
Steering by the turn rate rolls the robot over unless tilt costs more than heading: weight 5
(docs/results/locomotion.md).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from torch import Tensor

from tasks.base import MujocoEnv
from tasks.crawler_gait import TripodGait
from tasks.schedule import Family, Schedule, Task, single_task
from tasks.spec import EnvSpec, register_env

CONTROL_DT = 0.01  # seconds: one action held for this long (frame skip 1, as the cheetah's; docs/results/locomotion.md)
PHYSICS_DT = 0.01  # seconds: MuJoCo timestep
GEAR = 8.0  # N·m, the most torque a servo applies
SERVO_KP = 10.0  # N·m/rad, servo stiffness (the actuator study's best of 10 and 20)
CTRL_COST = 0.01  # reward units per unit ‖a‖² (≤ 0.12 at full throttle on all 12 motors)
HEADING_WEIGHT = 1.0  # shaped score: per-step penalty at 90° off the heading
HEADING_LOOKAHEAD = 0.2  # s: the heading term scores the yaw the current turn rate reaches this much later
UPRIGHT_WEIGHT = 5.0  # shaped score: per-step penalty with the torso on its side (1 let the turning gait roll over)
RESET_NOISE_QPOS = 0.01  # std of initial joint angles (rad) and root position (m)
RESET_NOISE_QVEL = 0.1  # std of initial velocities
MAX_TRAIN_CRIPPLED = 3  # joints crippled in a training rollout: k ~ U{0..3}

TORSO_SIZE = (0.25, 0.12, 0.05)  # m, ellipsoid semi-axes
LEG_X = (0.18, 0.0, -0.18)  # m, hip positions along the torso: front, middle, rear
THIGH_LENGTH = 0.15  # m, horizontal, from hip to knee
SHIN_OUT, SHIN_DOWN = 0.05, 0.20  # m, foot offset from the knee: outward, downward
LIMB_RADIUS = 0.025  # m
HIP_RANGE = (-0.6, 0.6)  # rad, + swings the foot forward
KNEE_RANGE = (-0.5, 0.8)  # rad, + lifts the foot
JOINT_DAMPING = 0.5  # N·m·s/rad
JOINT_ARMATURE = 0.02  # kg·m²
FLOOR_FRICTION = (1.0, 0.005, 0.0001)  # sliding, torsional, rolling

LEG_NAMES = ("LF", "LM", "LR", "RF", "RM", "RR")  # left/right × front/middle/rear
JOINT_NAMES = tuple(f"{leg}_{part}" for leg in LEG_NAMES for part in ("hip", "knee"))
#: Fixed crippled set of the ``crippled`` test tasks.
CRIPPLED_JOINTS = ("RM_hip", "RM_knee", "LR_hip")
#: Legs of each tripod of the reference gait (alternate front/middle/rear across sides).
TRIPODS = (("LF", "RM", "LR"), ("RF", "LM", "RR"))

LIMB_RGBA = (0.85, 0.65, 0.3, 1.0)
TORSO_RGBA = (0.75, 0.55, 0.25, 1.0)
CRIPPLED_RGBA = (0.9, 0.05, 0.05, 1.0)

N_JOINTS = len(JOINT_NAMES)
OBS_NAMES: tuple[str, ...] = (
    ("root_x", "root_y", "root_z", "quat_w", "quat_x", "quat_y", "quat_z")
    + tuple(f"{j}_pos" for j in JOINT_NAMES)
    + ("root_vx", "root_vy", "root_vz", "root_wx", "root_wy", "root_wz")
    + tuple(f"{j}_vel" for j in JOINT_NAMES)
    + ("com_x", "com_y", "com_z", "com_vx", "com_vy", "com_vz")
    + ("up_z", "forward_z", "left_z", "yaw_sin", "yaw_cos", "vel_forward", "vel_left")
)
COM_X, COM_Y = OBS_NAMES.index("com_x"), OBS_NAMES.index("com_y")
UP_Z, YAW_SIN, YAW_COS = OBS_NAMES.index("up_z"), OBS_NAMES.index("yaw_sin"), OBS_NAMES.index("yaw_cos")
YAW_RATE = OBS_NAMES.index("root_wz")  # torso frame: the world yaw rate while upright


def build_model():
    """Compile the crawler and its floor into an ``mujoco.MjModel`` (timestep ``PHYSICS_DT``)."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = "crawler"
    spec.compiler.degree = False  # joint ranges in radians
    spec.option.timestep = PHYSICS_DT
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 640, 480

    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                           rgb1=(0.2, 0.3, 0.4), rgb2=(0.1, 0.15, 0.2))
    mat = spec.add_material(name="grid", texrepeat=(2, 2), texuniform=True)  # twice a metre
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    world = spec.worldbody
    world.add_light(pos=(0, 0, 4), dir=(0, 0, -1), type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    # Robot geoms collide with the floor only (contype 1, conaffinity 0 on the robot).
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(50, 50, 0.1),
                   material="grid", friction=FLOOR_FRICTION, contype=1, conaffinity=1)

    torso = world.add_body(name="torso", pos=(0, 0, 0.3))
    torso.add_freejoint(name="root")
    torso.add_geom(name="torso", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=TORSO_SIZE,
                   rgba=TORSO_RGBA, contype=1, conaffinity=0)
    cam = torso.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                           pos=(0.9, -1.5, 0.9))
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = (0.857, 0.514, 0, -0.235, 0.392, 0.889)  # at the torso, from the front right

    for leg in LEG_NAMES:
        side = 1.0 if leg[0] == "L" else -1.0
        x = LEG_X["FMR".index(leg[1])]
        thigh = torso.add_body(name=f"{leg}_thigh", pos=(x, side * TORSO_SIZE[1] * 0.9, 0))
        thigh.add_joint(name=f"{leg}_hip", type=mujoco.mjtJoint.mjJNT_HINGE, axis=(0, 0, -side),
                        range=HIP_RANGE, damping=JOINT_DAMPING, armature=JOINT_ARMATURE)
        thigh.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=(LIMB_RADIUS, 0, 0),
                       fromto=(0, 0, 0, 0, side * THIGH_LENGTH, 0), rgba=LIMB_RGBA,
                       contype=1, conaffinity=0)
        shin = thigh.add_body(name=f"{leg}_shin", pos=(0, side * THIGH_LENGTH, 0))
        shin.add_joint(name=f"{leg}_knee", type=mujoco.mjtJoint.mjJNT_HINGE, axis=(side, 0, 0),
                       range=KNEE_RANGE, damping=JOINT_DAMPING, armature=JOINT_ARMATURE)
        shin.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=(LIMB_RADIUS, 0, 0),
                      fromto=(0, 0, 0, 0, side * SHIN_OUT, -SHIN_DOWN), rgba=LIMB_RGBA,
                      contype=1, conaffinity=0)

    # The observation's centre of mass and its velocity (also what batched rollouts read back).
    spec.add_sensor(name="com", type=mujoco.mjtSensor.mjSENS_SUBTREECOM, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="torso")
    spec.add_sensor(name="com_vel", type=mujoco.mjtSensor.mjSENS_SUBTREELINVEL,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname="torso")
    for name in JOINT_NAMES:
        lo, hi = joint_range(name)
        # force = kp·(centre + half·ctrl) − kp·q: a position servo whose target spans the range
        spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=(1, 0, 0, 0, 0, 0), ctrllimited=True, ctrlrange=(-1, 1),
                          gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[SERVO_KP * (hi - lo) / 2] + [0] * 9,
                          biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                          biasprm=[SERVO_KP * (hi + lo) / 2, -SERVO_KP, 0] + [0] * 7,
                          forcelimited=True, forcerange=(-GEAR, GEAR))
    return spec.compile()


def joint_range(name: str) -> tuple[float, float]:
    """(low, high) angle of a joint in ``JOINT_NAMES`` (rad)."""
    return HIP_RANGE if name.endswith("hip") else KNEE_RANGE


def tripod_gait(t: int, period: int = 10, lift: float = 1.0, swing: float = 1.0) -> np.ndarray:
    """Open-loop alternating-tripod gait at control step ``t`` (a reference walk, not a policy).

    Each tripod's hips follow ``swing·sin φ``; its knees get ``+lift`` (raise the foot) while the
    hips swing forward (cos φ > 0) and ``−lift`` (press down) otherwise. The two tripods are half a
    period apart.
    ``period`` is in control steps. Shapes: -> (12,).
    """
    phase = 2.0 * math.pi * t / period
    action = np.zeros(N_JOINTS)
    for k, tripod in enumerate(TRIPODS):
        phi = phase + math.pi * k
        for leg in tripod:
            i = JOINT_NAMES.index(f"{leg}_hip")
            action[i] = swing * math.sin(phi)
            action[i + 1] = lift * math.copysign(1.0, math.cos(phi))
    return action


def heading_reward(obs: Tensor, action: Tensor, next_obs: Tensor, heading: float = 0.0,
                   dt: float = CONTROL_DT) -> Tensor:
    """Progress of the centre of mass along ``heading`` (rad, world) per ``dt`` (s), minus the
    control cost. At heading 0 this is exactly the forward reward Δcom_x/dt − CTRL_COST·‖a‖².
    Shapes: obs (..., 50), action (..., 12), next_obs (..., 50) -> (...).
    """
    dx = next_obs[..., COM_X] - obs[..., COM_X]
    dy = next_obs[..., COM_Y] - obs[..., COM_Y]
    progress = dx * math.cos(heading) + dy * math.sin(heading)  # exactly dx at heading 0
    return progress / dt - CTRL_COST * (action * action).sum(-1)


def joint_mask(crippled: tuple[str, ...] | list[str] = ()) -> np.ndarray:
    """The {0, 1}^12 actuator mask with ``crippled`` joints (names from ``JOINT_NAMES``) at 0."""
    mask = np.ones(N_JOINTS)
    for name in crippled:
        mask[JOINT_NAMES.index(name)] = 0.0
    return mask


def _task(name: str, crippled: tuple[str, ...] = (), heading: float = 0.0) -> Task:
    return Task(name, {"joint_mask": joint_mask(crippled)}, {"heading": heading})


TASKS = {
    t.name: t
    for t in (
        _task("normal"),
        _task("crippled", CRIPPLED_JOINTS),
        _task("turn", heading=math.pi / 2),
        _task("crippled-turn", CRIPPLED_JOINTS, heading=math.pi / 2),
    )
}


def _sample_train(rng: np.random.Generator) -> Schedule:
    """k ~ U{0..MAX_TRAIN_CRIPPLED} random joints crippled for the whole rollout, heading 0."""
    k = int(rng.integers(MAX_TRAIN_CRIPPLED + 1))
    crippled = tuple(JOINT_NAMES[i] for i in sorted(rng.choice(N_JOINTS, size=k, replace=False)))
    return single_task(_task("train", crippled), "cripple")


class CrawlerEnv(MujocoEnv):
    """The six-legged crawler; see the module docstring for observation, reward and tasks."""

    env_name = "crawler"
    CONTROL_DT = CONTROL_DT
    obs_names = OBS_NAMES
    position_columns = ("root_x", "root_y", "com_x", "com_y")

    @classmethod
    def upright(cls, obs: np.ndarray) -> np.ndarray:
        # The torso's up axis points above the horizon.
        return np.asarray(obs)[..., OBS_NAMES.index("up_z")] > 0.0

    def __init__(self, family: str = "cripple", schedule=None, max_steps: int | None = None,
                 render_mode: str | None = None, control_dt: float | None = None, **render: Any) -> None:
        super().__init__(family, schedule, max_steps, render_mode, control_dt, **render)
        self._set_model(build_model())
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (N_JOINTS,), np.float64)
        self._mask = np.ones(N_JOINTS)
        self._torso = self.model.body("torso").id
        # The body each joint moves directly, and the geoms of that body (drawn red when crippled).
        joint_body = [int(self.model.jnt_bodyid[self.model.joint(n).id]) for n in JOINT_NAMES]
        self._joint_geoms = [np.flatnonzero(self.model.geom_bodyid == b) for b in joint_body]
        self._rgba = self.model.geom_rgba.copy()
        self._init_qpos = self._standing_qpos()

    def _standing_qpos(self) -> np.ndarray:
        """Default pose with the torso lowered until the lowest foot touches the floor."""
        import mujoco

        qpos = self.model.qpos0.copy()
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        legs = [g for geoms in self._joint_geoms for g in geoms]
        bottom = min(self._lowest_point(g) for g in legs)
        qpos[2] -= bottom
        return qpos

    def _lowest_point(self, geom: int) -> float:
        """World z of the lowest point of a capsule geom (its end caps' bottoms)."""
        radius, half = self.model.geom_size[geom, :2]
        centre, axis = self.data.geom_xpos[geom], self.data.geom_xmat[geom].reshape(3, 3)[:, 2]
        return float(centre[2] - abs(axis[2]) * half - radius)

    # ---- MoleEnv hooks ---------------------------------------------------------------------
    def _reset_state(self, rng: np.random.Generator) -> None:
        import mujoco

        mujoco.mj_resetData(self.model, self.data)
        qpos = self._init_qpos + rng.normal(0.0, RESET_NOISE_QPOS, size=self.model.nq)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        qpos[2] = self._init_qpos[2] + abs(qpos[2] - self._init_qpos[2])  # never start in the floor
        self.data.qpos[:] = qpos
        self.data.qvel[:] = rng.normal(0.0, RESET_NOISE_QVEL, size=self.model.nv)
        mujoco.mj_forward(self.model, self.data)

    def _apply_task(self, task: Task) -> None:
        self._mask = np.asarray(task.perturbation["joint_mask"], dtype=np.float64)
        self.model.geom_rgba[:] = self._rgba
        for j in np.flatnonzero(self._mask == 0.0):
            self.model.geom_rgba[self._joint_geoms[j]] = CRIPPLED_RGBA

    def ctrl(self, action: np.ndarray) -> np.ndarray:
        """Servo targets the current task makes of ``action``: the action, with a crippled joint's
        target at its centre (0) whatever it was commanded. Shapes: (..., 12) -> (..., 12)."""
        return np.asarray(action, dtype=np.float64) * self._mask

    def observe_states(self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """Observations of a batch of states; ``sensordata`` holds the torso subtree's centre of
        mass and its velocity (the model's two sensors). Shapes: (..., nq), (..., nv), (..., 6) -> (..., 50)."""
        quat = qpos[..., 3:7] / np.linalg.norm(qpos[..., 3:7], axis=-1, keepdims=True)
        w, x, y, z = np.moveaxis(quat, -1, 0)
        # torso forward and left axes in the world frame (rotation matrix columns 0 and 1)
        forward = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)
        left = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=-1)
        up_z = 1 - 2 * (x * x + y * y)
        yaw = np.arctan2(forward[..., 1], forward[..., 0])
        vel = qvel[..., :3]
        extra = np.stack([up_z, forward[..., 2], left[..., 2], np.sin(yaw), np.cos(yaw),
                          (vel * forward).sum(-1), (vel * left).sum(-1)], axis=-1)
        return np.concatenate([qpos, qvel, sensordata[..., :3], sensordata[..., 3:6], extra], axis=-1)

    def forward_position(self) -> float:
        return float(self.data.subtree_com[self._torso, 0])

    def reward(self, obs: Tensor, action: Tensor, next_obs: Tensor,
               command: Mapping[str, float]) -> Tensor:
        """Heading reward (``heading_reward``) with the command's heading, 0 when absent.

        Shapes: obs (..., 50), action (..., 12), next_obs (..., 50) -> (...).
        """
        heading = float(command.get("heading", 0.0))
        return heading_reward(obs, action, next_obs, heading, self.control_dt)

    def shaping(self, obs: Tensor, action: Tensor, next_obs: Tensor,
                command: Mapping[str, float]) -> Tensor:
        """HEADING_WEIGHT·(1 − cos(yaw + τ·ω_z − h)) + UPRIGHT_WEIGHT·(1 − up_z) of the next state,
        τ = ``HEADING_LOOKAHEAD``: within a 0.1 s plan the yaw itself barely moves, its rate does,
        so scoring where the turn rate leads is what lets the planner steer back.

        Shapes: obs (..., 50), action (..., 12), next_obs (..., 50) -> (...).
        """
        h = float(command.get("heading", 0.0))
        cos_err = next_obs[..., YAW_COS] * math.cos(h) + next_obs[..., YAW_SIN] * math.sin(h)
        sin_err = next_obs[..., YAW_SIN] * math.cos(h) - next_obs[..., YAW_COS] * math.sin(h)
        turn = HEADING_LOOKAHEAD * next_obs[..., YAW_RATE]
        facing = cos_err * turn.cos() - sin_err * turn.sin()  # cos(yaw − h + turn)
        return HEADING_WEIGHT * (1.0 - facing) + UPRIGHT_WEIGHT * (1.0 - next_obs[..., UP_Z])

    def action_family(self) -> TripodGait:
        """Alternating-tripod gaits at this env's control step (``tasks.crawler_gait``)."""
        return TripodGait(self.control_dt, JOINT_NAMES, TRIPODS[0])

    def _camera(self) -> int | str:
        return "track"


SPEC = register_env(
    EnvSpec(
        name="crawler",
        env_class=CrawlerEnv,
        families={
            "cripple": Family(
                "cripple", "time", TASKS, _sample_train,
                "six-legged crawler; 0-3 random joints crippled per training rollout",
            )
        },
        schedules={
            "normal": ("cripple", "normal:2000"),
            "crippled": ("cripple", "crippled:2000"),
            "turn": ("cripple", "turn:2000"),
            "alternate500": ("cripple", "(normal:500,crippled:500)*2"),
            "alternate100": ("cripple", "(normal:100,crippled:100)*10"),
            "walk-turn-cripple": ("cripple", "normal:500,turn:500,crippled:500,normal:500"),
        },
        description="six-legged crawler with crippled joints (paper Sec. 5, S in R^50, A in R^12)",
        paper_schedules=("crippled", "alternate500", "walk-turn-cripple"),  # Fig. 10, 11
    )
)

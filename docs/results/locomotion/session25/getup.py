"""From a lying-flat crawler (all knees up 50 steps), does the oracle gait planner walk?
usage: getup.py plain|stance|lock STEPS [SCHEDULE] [FLAT 0/1]
(lock: the crippled joints hold their centre; written while the task still made them limp)"""
import math, sys, time
import numpy as np, torch
from pathlib import Path as _P; sys.path.insert(0, str(_P(__file__).resolve().parents[4]))
import tasks
from tasks.crawler_gait import TripodGait
from tasks import crawler
from mole_cli.diagnostics.locomotion import OraclePlanner, com_xy
from mole_cli.planning.planner import planner_config
torch.set_num_threads(1)

class StanceGait(TripodGait):
    names = ("period", "swing", "lift", "turn", "stance")
    def __init__(self, *a):
        super().__init__(*a)
        self.low = torch.tensor((0.1, 0.0, 0.0, -1.0, -1.0)); self.high = torch.tensor((0.6, 1.0, 1.0, 1.0, 1.0))
    def sequences(self, params, phase, horizon):
        p = params.float()
        period, swing, lift, turn, stance = (p[:, i, None, None] for i in range(5))
        steps = torch.arange(horizon, dtype=torch.float32)[None, :, None]
        phi = phase + 2 * math.pi * self.dt * steps / period + self._offset
        side = 1 + turn * (2 * self._left - 1)
        actions = torch.where(self._hip, swing * side * torch.sin(phi), stance + lift * torch.sign(torch.cos(phi)))
        return actions.clamp(-1.0, 1.0).transpose(0, 1)

mode, steps = sys.argv[1], int(sys.argv[2])
schedule = sys.argv[3] if len(sys.argv) > 3 else "normal"
flat = int(sys.argv[4]) if len(sys.argv) > 4 else 1
env = tasks.ENVS["crawler"].make("cripple", schedule, max_steps=steps + 100)
if mode == "lock":
    base_apply = env._apply_task
    def apply(task):
        base_apply(task)
        env.model.actuator_gear[:, 0] = 1.0
    env._apply_task = apply
    env.ctrl = lambda a: np.asarray(a, dtype=np.float64) * env._mask
if mode == "stance":
    env.action_family = lambda: StanceGait(env.control_dt, crawler.JOINT_NAMES, crawler.TRIPODS[0])
obs, _ = env.reset(seed=0)
knees = np.array([1.0 if j.endswith("knee") else 0.0 for j in crawler.JOINT_NAMES])
for _ in range(50 * flat):
    obs, *_ = env.step(knees)
UP = crawler.OBS_NAMES.index("up_z")
print("flat: z %.3f up_z %.3f" % (obs[2], obs[UP]))
pl = OraclePlanner(env, planner_config("gait"), 0, "shaped")
x0 = com_xy(env, obs)[0]; t0 = time.time(); ret = 0.0
for t in range(steps):
    a = pl(obs); obs, r, *_ = env.step(a); ret += r
    if (t + 1) % 50 == 0:
        print(t + 1, "ret %.1f x %.3f z %.3f up_z %.3f params %s (%.0f s)" % (ret, com_xy(env, obs)[0] - x0, obs[2], obs[UP],
              np.round(pl.planner.params.numpy(), 2), time.time() - t0), flush=True)

"""Delayed-knowledge oracle: the true simulator as the planner's model, but after the switch to
sign-negative at step SWITCH it keeps simulating the *normal* motors for D more steps (what a
method that needs D steps of data to learn the new task plans with, at best), then the true ones.
Usage: delayed_oracle.py D STEPS SEED [POSTURE_WEIGHT] -> one JSON line."""
import json, sys, time
import numpy as np, torch
import tasks, tasks.cheetah as c
from mole_cli.diagnostics.locomotion import OraclePlanner
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER

D, STEPS, SEED = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
if len(sys.argv) > 4:
    c.POSTURE_WEIGHT = float(sys.argv[4])
SWITCH = 500
torch.set_num_threads(2)
env = tasks.ENVS["cheetah"].make("malfunction", "alternate500", max_steps=STEPS)
truth = env.ctrl

class Believer:
    def ctrl(self, a):
        t = env.t
        if t < SWITCH or t >= SWITCH + D:
            scale = np.ones(6) if t < SWITCH else -np.ones(6)
        else:
            scale = np.ones(6)
        return np.clip(scale * a, -1, 1)

planner = OraclePlanner(env, planner_config(DEFAULT_PLANNER), SEED, "shaped")
belief = Believer()
# the planner's rollouts read env.ctrl; the env's own step uses its _action_scale, not env.ctrl
planner.env = type("E", (), {"model": env.model, "data": env.data, "frame_skip": env.frame_skip, "ctrl": belief.ctrl,
                             "observe_states": env.observe_states, "score": env.score,
                             "current_command": env.current_command})()
obs, _ = env.reset(seed=SEED)
pitch, x, rew = [], [], []
t0 = time.time()
for i in range(STEPS):
    a = planner(obs)
    obs, r, *_ = env.step(a)
    pitch.append(obs[2]); x.append(obs[18]); rew.append(r)
pitch, x, rew = map(np.array, (pitch, x, rew))
up = np.cos(pitch) > 0
after = up[SWITCH:]
ff = int(np.argmin(after)) if not after.all() else None
print(json.dumps({"D": D, "seed": SEED, "pw": c.POSTURE_WEIGHT, "steps": STEPS,
                  "upright_after_switch": float(after.mean()), "first_flip_after_switch": ff,
                  "speed_before": float((x[SWITCH - 1] - x[0]) / (SWITCH * 0.01)),
                  "ret_after": float(rew[SWITCH:].sum()), "dx_after": float(x[-1] - x[SWITCH - 1]),
                  "max_pitch_after": float(np.abs(pitch[SWITCH:]).max()), "wall_s": time.time() - t0}))

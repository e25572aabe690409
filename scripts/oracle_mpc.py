"""Crawler diagnostic: the paper's random-shooting planner (N uniform action sequences x horizon
10) with the TRUE simulator in place of the learned model. What it reaches bounds what any learned
model can give this planner and reward; the gap to the trials is the model's share.

Usage: python scripts/oracle_mpc.py SCHEDULE STEPS [N]   (e.g. normal 100; ~2.4 s per step on one core)

The candidates are rolled out with ``mujoco.rollout`` from the current full physics state and scored
by the torso's (root) x progress over the horizon minus the control cost; the env's own reward
(centre-of-mass progress) is what is summed and printed. Seeded: env seed 0, candidates seed 0.
"""

from __future__ import annotations

import sys
import time

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout

import tasks  # noqa: F401  (registers the envs)
from tasks.crawler import COM_X, CTRL_COST

HORIZON = 10


def main(schedule: str, steps: int, n: int = 1000) -> None:
    env = gym.make("mole/crawler-cripple-v0", schedule=schedule).unwrapped
    obs, _ = env.reset(seed=0)
    m, d, fs = env.model, env.data, env.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    rng = np.random.default_rng(0)
    scratch = [mujoco.MjData(m)]
    total, x0, t0 = 0.0, obs[COM_X], time.time()
    for t in range(steps):
        mujoco.mj_getState(m, d, state, spec)
        actions = rng.uniform(-1.0, 1.0, (n, HORIZON, env.action_space.shape[0]))
        ctrl = np.repeat(actions * env._mask, fs, axis=1)  # crippled joints apply nothing, as in the env
        states, _ = rollout.rollout(m, scratch, state[None], ctrl)
        progress = states[:, -1, 1] - state[1]  # full-physics state = (time, qpos, ...): qpos[0] is root x
        score = progress / env.control_dt - CTRL_COST * (actions ** 2).sum(axis=(1, 2))
        obs, reward, *_ = env.step(actions[int(np.argmax(score)), 0])
        total += float(reward)
        if (t + 1) % 50 == 0:
            print(f"step {t + 1}: return {total:.1f}, x {obs[COM_X] - x0:.2f} m, {time.time() - t0:.0f} s", flush=True)
    print(f"{schedule}: {steps} steps, return {total:.1f} ({total / steps:.3f} per step), "
          f"speed {(obs[COM_X] - x0) / (steps * env.control_dt):.3f} m/s")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), *(int(a) for a in sys.argv[3:4]))

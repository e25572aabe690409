"""Planner-ceiling diagnostic: the paper's random-shooting planner (N uniform action sequences x
horizon 10, best predicted return acts) with the TRUE simulator in place of the learned model.
What it reaches bounds what any learned model can give this planner and reward; whether it flips
the cheetah tells a reward/horizon problem from a model problem.

Usage: python scripts/oracle_mpc.py ENV-FAMILY SCHEDULE STEPS [--candidates N] [--control-dt S] [--posture W]
       e.g. crawler-cripple normal 100; cheetah-slopes basin 200   (1-2.5 s per step on one core)

Candidates are rolled out with ``mujoco.rollout`` from the current full physics state, with the
task's own action->motor map (``env.ctrl``: malfunction multipliers, crippled joints), and scored
by the root body's x progress over the horizon minus the control cost. The env's own reward
(centre-of-mass progress) is what is summed and printed, with the share of steps upright and
the first flipped step. ``--posture W`` (cheetah only) tries a posture term in the score:
W · Σ_h (1 − cos pitch_h) is subtracted, pitch being the torso's hinge angle. Seeded: env seed 0,
candidates seed 0.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout

import tasks  # noqa: F401  (registers the envs)
from tasks import cheetah, crawler

HORIZON = 10
CTRL_COST = {"cheetah": cheetah.CTRL_COST, "crawler": crawler.CTRL_COST}


def main(name: str, schedule: str, steps: int, n: int = 1000, control_dt: float | None = None,
         posture: float = 0.0) -> None:
    env = gym.make(f"mole/{name}-v0", schedule=schedule, control_dt=control_dt).unwrapped
    cost = CTRL_COST[name.split("-")[0]]
    obs, _ = env.reset(seed=0)
    m, d, fs = env.model, env.data, env.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    rng = np.random.default_rng(0)
    scratch = [mujoco.MjData(m)]
    total, x0, t0, upright, first_flip = 0.0, env.forward_position(), time.time(), 0, -1
    for t in range(steps):
        mujoco.mj_getState(m, d, state, spec)
        actions = rng.uniform(-1.0, 1.0, (n, HORIZON, env.action_space.shape[0]))
        # env.ctrl is the current task's map; a schedule switching inside the horizon is not foreseen.
        states, _ = rollout.rollout(m, scratch, state[None], np.repeat(env.ctrl(actions), fs, axis=1))
        progress = states[:, -1, 1] - state[1]  # full-physics state = (time, qpos, ...): qpos[0] is root x
        score = progress / env.control_dt - cost * (actions ** 2).sum(axis=(1, 2))
        if posture:  # the cheetah's qpos = (rootx, rootz, rooty, ...): state index 3 is its pitch
            score -= posture * (1.0 - np.cos(states[:, fs - 1::fs, 3])).sum(axis=1)
        obs, reward, *_ = env.step(actions[int(np.argmax(score)), 0])
        total += float(reward)
        up = bool(env.upright(obs))
        upright += up
        if not up and first_flip < 0:
            first_flip = t
        if (t + 1) % 50 == 0:
            print(f"step {t + 1}: return {total:.1f}, x {env.forward_position() - x0:.2f} m, "
                  f"{time.time() - t0:.0f} s", flush=True)
    print(f"{name} {schedule} at {1 / env.control_dt:.0f} Hz: {steps} steps, return {total:.1f} ({total / steps:.3f} per step), "
          f"speed {(env.forward_position() - x0) / (steps * env.control_dt):.3f} m/s, upright {upright / steps:.0%}, "
          f"first flip {'never' if first_flip < 0 else f'step {first_flip}'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("name")
    ap.add_argument("schedule")
    ap.add_argument("steps", type=int)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--control-dt", type=float, default=None, help="seconds per action (default: the env's)")
    ap.add_argument("--posture", type=float, default=0.0, help="weight of the posture term (cheetah only)")
    a = ap.parse_args()
    if a.posture and not a.name.startswith("cheetah"):
        ap.error("--posture is for the cheetah only (its pitch is qpos[2])")
    main(a.name, a.schedule, a.steps, a.candidates, a.control_dt, a.posture)

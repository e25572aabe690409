"""Issue-3 diagnostic: would a differently actuated crawler be easier to learn?

Usage: python scripts/crawler_actuator_study.py

For four actuator designs of the crawler, collects 32 training and 8 held-out rollouts of 150
uniformly random steps under training tasks (0-3 joints crippled: no torque at all), then prints
a linear least-squares model's held-out normalised MSE, a 3x256 dynamics model's (40 epochs of
the plain model's supervised training) training and held-out normalised MSE, the share of steps
a joint ends within 0.05 rad of a limit, and the mean |com_vx|. Designs:
  torque 8   the shipped crawler: torque = 8 N·m x action
  torque 4   half the torque
  servo 10/20  a position servo: torque = kp (centre + half-range x action - angle), kp in N·m/rad,
             clamped to the shipped ±8 N·m; the action sets a target inside the joint's range
The designs are made by editing the compiled model's actuators in place; nothing here changes
the shipped task. Seeded; one thread.
"""
from __future__ import annotations

import mujoco
import numpy as np
import torch

import sys
from pathlib import Path

import tasks
from mole_cli.runtime import derive_seeds
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.fit import train_supervised
from mole_cli.stages.models import model_config_for
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from tasks.crawler import GEAR, HIP_RANGE, JOINT_NAMES, KNEE_RANGE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from crawler_predictability import linear_mse, near_limits  # noqa: E402  (a sibling script, not a package)


def configure(model, kind: str, k: float) -> dict:
    """Turn the crawler's actuators into design (kind, k); returns their full-strength gains and biases."""
    for i, j in enumerate(JOINT_NAMES):
        lo, hi = HIP_RANGE if j.endswith("hip") else KNEE_RANGE
        if kind == "torque":
            model.actuator_gear[i, 0] = k
        else:  # position servo: torque = kp (centre + half·ctrl − q), clamped to ±GEAR
            model.actuator_gear[i, 0] = 1.0
            model.actuator_gaintype[i] = mujoco.mjtGain.mjGAIN_FIXED
            model.actuator_biastype[i] = mujoco.mjtBias.mjBIAS_AFFINE
            model.actuator_gainprm[i, 0] = k * (hi - lo) / 2
            model.actuator_biasprm[i, :3] = (k * (hi + lo) / 2, -k, 0.0)
            model.actuator_forcelimited[i] = 1
            model.actuator_forcerange[i] = (-GEAR, GEAR)
    return {"gain": model.actuator_gainprm.copy(), "bias": model.actuator_biasprm.copy()}


def rollouts(kind: str, k: float, n: int, steps: int, seed: int):
    env = tasks.ENVS["crawler"].make("cripple")
    env.reset(seed=0)
    full = configure(env.model, kind, k)
    buf = RolloutBuffer(env.observation_space.shape[0], env.action_space.shape[0])
    for s in derive_seeds(seed, n, 0):
        obs, _ = env.reset(seed=s)
        mask = np.asarray(env.task.perturbation["joint_mask"])
        # crippled = no torque at all (a servo's bias would otherwise still act)
        env.model.actuator_gainprm[:] = full["gain"]
        env.model.actuator_biasprm[:] = full["bias"]
        env.model.actuator_gainprm[mask == 0, 0] = 0
        env.model.actuator_biasprm[mask == 0, :3] = 0
        rng = np.random.default_rng(s)
        O, A = [obs], []
        for _ in range(steps):
            a = rng.uniform(-1, 1, 12)
            obs, *_ = env.step(a)
            O.append(obs)
            A.append(a)
        buf.add(np.array(O), np.array(A), ["train"] * steps, iteration=0)
    data = buf.all_transitions()
    # a joint is either near its lower or near its upper limit, never both (ranges > 0.1 rad)
    near = float(np.mean([lower + upper for lower, upper in near_limits(data.next_obs, env.obs_names).values()]))
    return env, data, near


def study(kind: str, k: float) -> None:
    env, tr, near = rollouts(kind, k, 32, 150, 1)
    _, va, _ = rollouts(kind, k, 8, 150, 2)
    cfg = model_config_for(env, (256, 256, 256))
    model = DynamicsModel(cfg, Normaliser.fit(tr, cfg))
    _, lin = linear_mse(tr, va, list(cfg.input_keep))
    g = torch.Generator().manual_seed(0)
    res = train_supervised(model, init_params(cfg, g), tr, 40, 256, g)
    p = res.params
    with torch.no_grad():
        mtr, mva = float(model.loss(p, tr)), float(model.loss(p, va))
    speed = float((va.next_obs[:, env.obs_names.index("com_vx")]).abs().mean())
    print(f"| {kind} {k} | {lin:.3f} | {mtr:.3f} | {mva:.3f} | {near:.2f} | {speed:.3f} |", flush=True)


def main() -> None:
    torch.set_num_threads(1)
    print("| actuators | linear held-out | 3x256 train | 3x256 held-out | steps near a joint limit | mean |com_vx| |")
    print("|---|---|---|---|---|---|")
    for kind, k in (("torque", 8.0), ("torque", 4.0), ("servo", 10.0), ("servo", 20.0)):
        study(kind, k)


if __name__ == "__main__":
    main()

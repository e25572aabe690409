"""Where a meta-training collection step's time goes: MPC + k-shot rollouts as `mole meta-train`
collects them (a fresh agent per rollout, K and η of the paper preset, the preset's planner).

Usage: PYTHONPATH=. python docs/results/speed/session42/collect_step.py RUN_DIR [--rollouts 4] [--precision bf16]

RUN_DIR is a meta-train output (its prior.safetensors and config). Prints, per rollout and over
all: wall per step, and the agent's plan and update milliseconds, so the rest (simulation,
recording, Python) is the difference.
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import tasks
from mole_cli.config import meta_train_config
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent
from mole_cli.runtime import configure_cpu

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("--rollouts", type=int, default=4)
parser.add_argument("--precision", default="bf16")
args = parser.parse_args()
configure_cpu(2)

saved = json.loads((args.run / "state.json").read_text())["config"]
cfg = meta_train_config(saved["env"], saved["family"], saved["preset"], precision=args.precision)
env = tasks.ENVS[saved["env"]].make(saved["family"])
params, model, _ = load_model(args.run / "prior.safetensors")
steps = cfg.steps_per_iteration // cfg.tasks_per_iteration
walls, plans, updates = [], [], []
for r in range(args.rollouts):
    agent = make_agent(model, params, "kshot", env.action_space.low, env.action_space.high, seed=r, k=cfg.k,
                       lr=cfg.inner_lr, planner=cfg.planner_settings(), family=env.action_family())
    score = env.score_fn(cfg.score)
    obs, _ = env.reset(seed=r)
    w, p, u = [], [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        step = agent.act(obs, score)
        action = np.clip(step.action, env.action_space.low, env.action_space.high)
        nxt, *_ = env.step(action)
        agent.observe(obs, action, nxt)
        obs = nxt
        w.append(1e3 * (time.perf_counter() - t0))
        p.append(step.plan_ms)
        u.append(step.update_ms)
    print(f"rollout {r}: {steps} steps, wall median {statistics.median(w):.2f} ms (first 3: "
          f"{', '.join(f'{x:.0f}' for x in w[:3])}), mean {statistics.mean(w):.2f}; plan median "
          f"{statistics.median(p):.2f}, update median {statistics.median(u):.2f}")
    walls += w
    plans += p
    updates += u
print(f"all: wall median {statistics.median(walls):.2f} ms, mean {statistics.mean(walls):.2f}; plan median "
      f"{statistics.median(plans):.2f} mean {statistics.mean(plans):.2f}; update median "
      f"{statistics.median(updates):.2f} mean {statistics.mean(updates):.2f}; planner {cfg.planner_settings()}")

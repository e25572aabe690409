"""How far ahead must the plan look on a crippled crawler task? The crawler's working planner
(gait CEM, shaped score) on held-out task T (`adaptation closed-loop`'s task) with planning horizon
H, planning with the true simulator carrying the task (``oracle``, as `session35/oracle_held_out.py`)
or with the shipped prior adapted by k-shot (``learned``, `adaptation closed-loop`'s trial).

usage: horizon.py oracle|learned TASK SEED STEPS HORIZON
"""
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
import tasks
from mole_cli.config import working_planner
from mole_cli.diagnostics.adaptation import HELD_OUT_STREAM, closed_loop_trial
from mole_cli.diagnostics.locomotion import OraclePlanner, run_episode
from mole_cli.planning.planner import planner_config


def oracle(task: int, seed: int, steps: int, horizon: int) -> dict:
    spec = tasks.ENVS["crawler"]
    schedule = spec.family("cripple").sample_train(np.random.default_rng([HELD_OUT_STREAM, task]))
    env = spec.make("cripple", schedule, max_steps=steps)
    config = planner_config(working_planner("crawler"), horizon=horizon)
    return asdict(run_episode(env, OraclePlanner(env, config, seed, "shaped"), steps, seed,
                              f"oracle:held-out-{task}:H{horizon}"))


def learned(task: int, seed: int, steps: int, horizon: int) -> dict:
    prior = ROOT / "mole_cli" / "priors" / "crawler-cripple" / "prior.safetensors"
    row = closed_loop_trial("crawler", "cripple", prior, task, seed, "kshot", steps=steps, precision="fp32",
                            horizon=horizon)
    return {**row, "speed": row["distance"] / (steps * tasks.ENVS["crawler"].make("cripple").dt)}


def main() -> None:
    torch.set_num_threads(1)
    kind = sys.argv[1]
    task, seed, steps, horizon = (int(a) for a in sys.argv[2:6])
    row = {"oracle": oracle, "learned": learned}[kind](task, seed, steps, horizon)
    print(json.dumps({**row, "task": task, "horizon": horizon}))


if __name__ == "__main__":
    main()

"""Is the true simulator a worse planning model than a learned one on a crippled crawler task
because the plan looks only 0.1 s ahead? The oracle of `session35/oracle_held_out.py` (gait CEM,
shaped score, the true simulator carrying held-out task T) with another planning horizon.

usage: oracle_horizon.py TASK SEED STEPS HORIZON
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
from mole_cli.diagnostics.adaptation import HELD_OUT_STREAM
from mole_cli.diagnostics.locomotion import OraclePlanner, run_episode
from mole_cli.planning.planner import planner_config


def main() -> None:
    torch.set_num_threads(1)
    task, seed, steps, horizon = (int(a) for a in sys.argv[1:5])
    spec = tasks.ENVS["crawler"]
    schedule = spec.family("cripple").sample_train(np.random.default_rng([HELD_OUT_STREAM, task]))
    env = spec.make("cripple", schedule, max_steps=steps)
    config = planner_config(working_planner("crawler"), horizon=horizon)
    stats = run_episode(env, OraclePlanner(env, config, seed, "shaped"), steps, seed, f"oracle:held-out-{task}:H{horizon}")
    print(json.dumps({**asdict(stats), "task": task, "horizon": horizon}))


if __name__ == "__main__":
    main()

"""Can the planner walk a held-out crawler task at all? The true simulator as its model.

The closed-loop diagnostic's held-out task T (`adaptation closed-loop`: the training task drawn
from seed stream [HELD_OUT_STREAM, T]), planned by the crawler's working planner (gait CEM, the
shaped score) with the true simulator carrying that task: the most any learned model, adapted or
not, could reach there.

usage: oracle_held_out.py TASK SEED [STEPS]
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
    task, seed = int(sys.argv[1]), int(sys.argv[2])
    steps = int(sys.argv[3]) if len(sys.argv) > 3 else 2000
    spec = tasks.ENVS["crawler"]
    schedule = spec.family("cripple").sample_train(np.random.default_rng([HELD_OUT_STREAM, task]))
    env = spec.make("cripple", schedule, max_steps=steps)
    config = planner_config(working_planner("crawler"))
    stats = run_episode(env, OraclePlanner(env, config, seed, "shaped"), steps, seed, f"oracle:held-out-{task}")
    print(json.dumps({**asdict(stats), "task": task, "perturbation": {k: np.asarray(v).tolist() for k, v in
                                                                     env.task.perturbation.items()}}))


if __name__ == "__main__":
    main()

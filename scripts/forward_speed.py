"""Mean forward speed of a trial (from steps.parquet) next to a random policy on the same schedule.

Usage: python scripts/forward_speed.py RUN_DIR [--steps 1000]
"""

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

import tasks


def main(run: Path, steps: int = 1000) -> None:
    s = json.loads((run / "summary.json").read_text())
    df = pq.read_table(run / "steps.parquet").to_pandas()
    spec = tasks.ENVS[s["env"]]
    env = spec.make(s["family"], s["schedule"], max_steps=steps)
    dt = env.dt
    mpc = (df["x"].iloc[-1] - df["x"].iloc[0]) / ((len(df) - 1) * dt)
    speeds = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        _, info = env.reset(seed=seed)
        x0 = info["x"]
        for _ in range(steps):
            _, _, _, _, info = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        speeds.append((info["x_next"] - x0) / (steps * dt))
    print(f"{s['env']} {s['schedule']} {s['method']}: MPC {mpc:.2f} m/s over {len(df)} steps; "
          f"random policy {np.mean(speeds):.2f} ± {np.std(speeds):.2f} m/s (3 seeds x {steps} steps)")


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[3]) if len(sys.argv) > 3 else 1000)

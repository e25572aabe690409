"""The learned side of `oracle_horizon.py`: k-shot from the shipped crawler prior on held-out task T
(`adaptation closed-loop`'s trial) with another planning horizon.

usage: learned_horizon.py TASK SEED STEPS HORIZON
"""
import json
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.diagnostics.adaptation import closed_loop_trial


def main() -> None:
    torch.set_num_threads(1)
    task, seed, steps, horizon = (int(a) for a in sys.argv[1:5])
    prior = ROOT / "mole_cli" / "priors" / "crawler-cripple" / "prior.safetensors"
    row = closed_loop_trial("crawler", "cripple", prior, task, seed, "kshot", steps=steps, precision="fp32",
                            horizon=horizon)
    print(json.dumps({**row, "horizon": horizon, "speed": row["distance"] / (steps * 0.01)}))


if __name__ == "__main__":
    main()

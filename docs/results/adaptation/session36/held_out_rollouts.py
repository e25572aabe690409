"""The crawler's held-out on-policy rollouts, kept as a file for `diagnostics.inner_step --rollouts`.

The same 12 unseen training-distribution tasks x 300 steps of k-shot MPC from the shipped prior
(fp32) that `adaptation held-out` and `diagnostics.ceiling` use, with the same seeds.

usage: held_out_rollouts.py OUT.parquet
"""
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.diagnostics.adaptation import held_out_rollouts


def main() -> None:
    torch.set_num_threads(1)
    priors = ROOT / "mole_cli" / "priors" / "crawler-cripple"
    held = held_out_rollouts("crawler", "cripple", priors / "prior.safetensors", priors / "mbrl.safetensors",
                             precision="fp32")
    held.buf.save(Path(sys.argv[1]))
    print("returns", [round(float(r), 1) for r in held.returns])


if __name__ == "__main__":
    main()

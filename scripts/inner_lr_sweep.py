"""Issue-3 diagnostic: held-out loss after one adapt step from a meta-train run's prior and plain
model, for several inner learning rates (is lr 0.01 too small a step to specialise?).

Usage: python scripts/inner_lr_sweep.py RUN_DIR [ITERATION]   (default: the last finished one)

Uses the run's checkpoints and its held-out rollouts of iterations 0..ITERATION; 256 windows of
K = M = 16, seeded.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch

from mole_cli.io.checkpoint import load_model
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.maml import adapted_loss

LRS = (0.003, 0.01, 0.03, 0.1)


def load_run(run: Path, it: int | None = None):
    """(iteration, model, prior params, plain params, held-out rollouts of iterations 0..it) of a
    meta-train run; ``it`` defaults to the last finished iteration (0-based)."""
    if it is None:
        it = json.loads((run / "state.json").read_text())["completed_iterations"] - 1
    prior, model, _ = load_model(run / "checkpoints" / f"iter{it:02d}-prior.safetensors")
    plain, _, _ = load_model(run / "checkpoints" / f"iter{it:02d}-mbrl.safetensors")
    val = RolloutBuffer.load(run / "data" / "val-iter00.parquet")
    for i in range(1, it + 1):
        val.extend(RolloutBuffer.load(run / "data" / f"val-iter{i:02d}.parquet"))
    return it, model, prior, plain, val


def main(run: Path, it: int | None = None) -> None:
    torch.set_num_threads(1)
    it, model, prior, plain, val = load_run(run, it)
    windows = val.sample_windows(256, 16, 16, torch.Generator().manual_seed(7))
    print(f"{run.name}, iteration {it + 1}: | inner lr | prior: before -> after | plain: before -> after | "
          "prior adapted / plain adapted |")
    for lr in LRS:
        a = adapted_loss(model, prior, windows, 16, 16, lr)
        b = adapted_loss(model, plain, windows, 16, 16, lr)
        print(f"| {lr} | {a[0]:.4f} -> {a[1]:.4f} | {b[0]:.4f} -> {b[1]:.4f} | {a[1] / b[1]:.3f} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]) - 1 if len(sys.argv) > 2 else None)

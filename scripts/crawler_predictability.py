"""Issue-3 diagnostic: how predictable is the crawler's one-step Δs in a meta-train run's data?

Usage: python scripts/crawler_predictability.py RUN_DIR   (e.g. runs/priors-paper/crawler-cripple)

Prints a linear least-squares model's normalised MSE on the run's training and held-out
transitions (the network's inputs plus a constant; targets z-scored on the training data, as the
dynamics model does), and the share of training steps each joint ends within 0.05 rad of one
of its limits.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.transitions import Transitions
from tasks.crawler import HIP_RANGE, JOINT_NAMES, KNEE_RANGE

NEAR = 0.05  # rad


def _load(run: Path, split: str):
    files = sorted((run / "data").glob(f"{split}-iter*.parquet"))
    buf = RolloutBuffer.load(files[0])
    for f in files[1:]:
        buf.extend(RolloutBuffer.load(f))
    return buf.all_transitions()


def linear_mse(train: Transitions, val: Transitions, keep: list[int]) -> tuple[float, float]:
    """A linear least-squares model of z-scored Δs (targets scaled on ``train``) from the kept
    obs columns, the action and a constant: its (training, held-out) mean squared error."""
    def features(t: Transitions) -> torch.Tensor:
        return torch.cat([t.obs[:, keep], t.action, torch.ones(len(t.obs), 1)], 1).double()

    y_train, y_val = (train.next_obs - train.obs).double(), (val.next_obs - val.obs).double()
    mean, std = y_train.mean(0), y_train.std(0) + 1e-8
    w = torch.linalg.lstsq(features(train), (y_train - mean) / std).solution
    return (float(((features(train) @ w - (y_train - mean) / std) ** 2).mean()),
            float(((features(val) @ w - (y_val - mean) / std) ** 2).mean()))


def near_limits(next_obs: torch.Tensor, names: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """Per joint, the share of steps it ends within NEAR rad of its (lower, upper) limit."""
    out = {}
    for j in JOINT_NAMES:
        q = next_obs[:, names.index(f"{j}_pos")]
        lo, hi = HIP_RANGE if j.endswith("hip") else KNEE_RANGE
        out[j] = (float(((q - lo) < NEAR).float().mean()), float(((hi - q) < NEAR).float().mean()))
    return out


def main(run: Path) -> None:
    torch.set_num_threads(1)
    env = tasks.ENVS["crawler"].make("cripple")
    keep = [i for i, n in enumerate(env.obs_names) if n not in env.position_columns]
    train, val = _load(run, "train"), _load(run, "val")
    err_train, err_val = linear_mse(train, val, keep)
    print(f"{run}: {len(train.obs)} training, {len(val.obs)} held-out transitions")
    print(f"linear model, normalised MSE: training {err_train:.3f}, held-out {err_val:.3f}")
    print(f"| joint | ends within {NEAR} rad of its lower limit | of its upper limit |")
    for j, (lower, upper) in near_limits(train.next_obs, env.obs_names).items():
        print(f"| {j} | {lower:.2f} | {upper:.2f} |")

if __name__ == "__main__":
    main(Path(sys.argv[1]))

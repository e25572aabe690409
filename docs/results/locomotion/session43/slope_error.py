"""How well the shipped terrain models predict the robot at the foot of a slope, and what one
adaptation step from the newest K transitions does there, against the flat start.

Usage: PYTHONPATH=. python docs/results/locomotion/session43/slope_error.py TRIALS_DIR [SCHEDULE ...]

TRIALS_DIR holds a terrain compare's trials (``<env>-<schedule>-<method>-s<seed>/steps.parquet``).
From each k-shot and mbrl trial of the schedules given (default hill, steep), windows of K support
+ M query transitions are cut from the trial's own steps: "flat" windows whose query lies before
x = 9 m, "foot" windows whose query lies past x = 9.8 m (the first piece begins at 10 m).
Printed per schedule and region: normalised query MSE of the plain model and of the prior, before
and after one step (the prior's own K and η; the plain model's online step 0.01), and of the plain
model fine-tuned with Adam on alternate 50-step blocks of the same trial's foot transitions,
scored on the blocks between them (the ceiling).
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.learning.maml import adapted_loss
from mole_cli.learning.transitions import Transitions
from mole_cli.online.methods import PLAIN_ONLINE_LR

PRIORS = Path("mole_cli/priors/cheetah-slopes")
M = 16


def transitions(steps: pd.DataFrame) -> tuple[Transitions, np.ndarray]:
    obs = torch.tensor(np.stack(steps["obs"].to_numpy()), dtype=torch.float32)
    act = torch.tensor(np.stack(steps["action"].to_numpy()), dtype=torch.float32)
    return Transitions(obs[:-1], act[:-1], obs[1:]), steps["x"].to_numpy()[1:]


def windows(tr: Transitions, x: np.ndarray, k: int, region: str) -> Transitions | None:
    inside = (lambda q: (q < 9.0).all()) if region == "flat" else (lambda q: (q > 9.8).all())
    starts = [s for s in range(0, len(tr) - k - M, 4) if inside(x[s + k:s + k + M])]
    if not starts:
        return None
    idx = torch.stack([torch.arange(s, s + k + M) for s in starts])
    return Transitions(tr.obs[idx], tr.action[idx], tr.next_obs[idx])


def ceiling(model, params, tr: Transitions, x: np.ndarray) -> float:
    """Plain model fine-tuned (Adam, 200 steps) on alternate blocks of 50 foot transitions, MSE on
    the blocks between them (contiguous blocks, so neighbouring steps do not leak the answer)."""
    foot = np.flatnonzero(x > 9.8)
    if len(foot) < 200:
        return float("nan")
    block = (np.arange(len(foot)) // 50) % 2
    fit, test = foot[block == 0], foot[block == 1]
    p = {n: v.detach().clone().requires_grad_(True) for n, v in params.items()}
    opt = torch.optim.Adam(p.values(), lr=1e-4)
    batch = tr[torch.tensor(fit)]
    for _ in range(200):
        opt.zero_grad()
        model.loss(p, batch).backward()
        opt.step()
    with torch.no_grad():
        before = float(model.loss(params, tr[torch.tensor(test)]))
        return float(model.loss(p, tr[torch.tensor(test)])) / before


def main() -> None:
    torch.set_num_threads(1)
    root, schedules = Path(sys.argv[1]), sys.argv[2:] or ["hill", "steep"]
    prior, pmodel, meta = load_model(PRIORS / "prior.safetensors")
    plain, model, _ = load_model(PRIORS / "mbrl.safetensors")
    trained = training_settings(meta)
    k, eta = trained["k"], trained["inner_lr"]
    print(f"K = {k}, M = {M}, prior η = {eta}, plain online step {PLAIN_ONLINE_LR}")
    print("| schedule | region | windows | plain: before -> after | prior: before -> after | prior after / plain after | plain fine-tuned on the foot / before |")
    print("|---|---|---|---|---|---|---|")
    for schedule in schedules:
        rows = {r: [] for r in ("flat", "foot")}
        ceil = []
        for run in sorted(root.glob(f"*-{schedule}-*-s*")):
            if run.name.split("-")[-2] not in ("kshot", "mbrl"):
                continue
            tr, x = transitions(pd.read_parquet(run / "steps.parquet"))
            ceil.append(ceiling(model, plain, tr, x))
            for region in rows:
                w = windows(tr, x, k, region)
                if w is not None:
                    rows[region].append((len(w.obs), adapted_loss(model, plain, w, k, M, PLAIN_ONLINE_LR),
                                         adapted_loss(pmodel, prior, w, k, M, eta)))
        for region, got in rows.items():
            n = sum(g[0] for g in got)
            wavg = lambda f: sum(g[0] * f(g) for g in got) / n  # noqa: E731
            pl = (wavg(lambda g: g[1][0]), wavg(lambda g: g[1][1]))
            pr = (wavg(lambda g: g[2][0]), wavg(lambda g: g[2][1]))
            c = f"{np.nanmean(ceil):.3f}" if region == "foot" else ""
            print(f"| {schedule} | {region} | {n} | {pl[0]:.3f} -> {pl[1]:.3f} | {pr[0]:.3f} -> {pr[1]:.3f} | "
                  f"{pr[1] / pl[1]:.3f} | {c} |")


if __name__ == "__main__":
    main()

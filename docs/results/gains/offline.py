"""Offline: what online adaptation of the shipped motor-malfunction prior learns from a
sign-negative trial's own closed-loop data, by which parameters it adapts.

Replays the windows (K = 64) of `source-trial/` (session 17's `continued` trial on sign-negative,
3 SGD steps per time step, fp32) through continued-style and k-shot-style updates, then asks each
adapted model to rank 256 uniform random 10-step action sequences by forward progress from 12
sign-negative states (`diagnostics.locomotion.ranking_correlation`: Spearman against the true
simulator). Also: the window loss on the next 64 transitions.

    python docs/results/gains/offline.py [THREADS] > docs/results/gains/offline.txt
"""

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from mole_cli.diagnostics.locomotion import ranking_correlation
from mole_cli.io.checkpoint import load_model
from mole_cli.learning import functional as fn
from mole_cli.learning.action_gain import GAIN, adaptation, fold
from mole_cli.learning.transitions import Transitions
from tasks.cheetah import CheetahEnv

HERE = Path(__file__).parent
K, STATES = 64, 12
torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
params, model, _ = load_model(HERE.parents[2] / "mole_cli/priors/cheetah-malfunction/prior.safetensors")
A = model.config.action_dim
steps = pq.read_table(HERE / "source-trial/steps.parquet").to_pandas()
obs = torch.tensor(np.stack(steps.obs.to_numpy()), dtype=torch.float32)
act = torch.tensor(np.stack(steps.action.to_numpy()), dtype=torch.float32)
reversed_env, normal_env = CheetahEnv("malfunction", "sign-negative"), CheetahEnv("malfunction", "normal")


def window(a: int, b: int) -> Transitions:
    return Transitions(obs[a:b], act[a:b], obs[a + 1:b + 1])


def ranking(network, env=reversed_env) -> float:
    return ranking_correlation(env, model, network, n_states=STATES, n_sequences=256, seed=0)


def action_columns(lr: float) -> dict:
    """Step only the first layer's action columns and its bias."""
    w = torch.zeros_like(params["l0.weight"])
    w[:, -A:] = lr
    return {**{k: 0.0 for k in params}, "l0.weight": w, "l0.bias": lr}


def row(name: str, init, loss_fn, step, to_network, updates: int, per_step: int, kshot: bool = False) -> None:
    p = init
    for s in range(K, K + updates):
        base = init if kshot else p
        p = base
        for _ in range(per_step):
            p = fn.sgd_step(loss_fn, p, window(s - K, s), step)
    end = K + updates
    with torch.no_grad():
        nxt = float(loss_fn(p, window(end, end + K)))
    gain = f" g = {[round(float(v), 2) for v in p[GAIN]]}" if GAIN in p else ""
    print(f"| {name} | {updates} | {nxt:.3f} | {ranking(to_network(p)):.3f} |{gain}", flush=True)


negated = fold(params, -torch.ones(A), model)
print(f"prior, ranking on normal states: {ranking(params, normal_env):.3f}")
print(f"prior, ranking on sign-negative states: {ranking(params):.3f}")
print(f"prior with every gain -1 (the exact model), on sign-negative: {ranking(negated):.3f}")
print()
print("| update (continued: from the last step's parameters; k-shot: one step from the prior) | updates | loss, next 64 | ranking |")
print("|---|---|---|---|")
net = adaptation(model, params, "network", 0.1)
for n_steps in (1, 3):
    for updates in (100, 300):
        row(f"continued, network, η 0.1 x {n_steps}", net.init, net.loss_fn, 0.1, net.to_network, updates, n_steps)
for lr in (1.0, 5.0):
    for updates in (100, 300):
        row(f"continued, first-layer action columns, {lr} x 3", params, model.loss, action_columns(lr), lambda p: p,
            updates, 3)
for lr in (0.1, 1.0, 5.0):
    ad = adaptation(model, params, "gains", 0.1, lr)
    for updates in (50, 100, 300):
        row(f"continued, gains, {lr} x 1", ad.init, ad.loss_fn, ad.step, ad.to_network, updates, 1)
for lr in (1.0, 5.0):
    ad = adaptation(model, params, "both", 0.1, lr)
    for updates in (50, 300):
        row(f"continued, both (network 0.1, gains {lr}) x 1", ad.init, ad.loss_fn, ad.step, ad.to_network, updates, 1)
for adapt, lr in (("network", 0.0), ("gains", 1.0), ("gains", 5.0), ("gains", 20.0), ("both", 5.0)):
    ad = adaptation(model, params, adapt, 0.1, lr)
    for updates in (50, 100, 300):
        row(f"k-shot, {adapt}" + ("" if adapt == "network" else f", gains {lr}"), ad.init, ad.loss_fn, ad.step,
            ad.to_network, updates, 1, kshot=True)

"""Pooled ranking correlation of a cheetah plain model over held-out seeds 0-2 (72 random-action
states), at the trial horizon: the per-state correlations of the three draws, one bootstrap interval."""
import json
import sys

import numpy as np

import tasks
from mole_cli.diagnostics.locomotion import state_correlations
from mole_cli.io.checkpoint import load_model
from mole_cli.report.intervals import bootstrap_mean

family, horizon, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
env = tasks.ENVS["cheetah"].make(family)
params, model, _ = load_model(f"mole_cli/priors/cheetah-{family}/mbrl.safetensors", expect_env="cheetah", expect_family=family)
per_seed, pooled = {}, []
for seed in (0, 1, 2):
    corr = np.asarray(state_correlations(env, model, params, horizon=horizon, seed=seed))
    corr = corr[np.isfinite(corr)]
    per_seed[seed] = float(corr.mean())
    pooled.extend(corr.tolist())
ci = bootstrap_mean(np.asarray(pooled))
row = dict(family=family, horizon=horizon, per_seed=per_seed, states=len(pooled), mean=ci.mean, lo=ci.lo, hi=ci.hi)
print(json.dumps(row))
json.dump(row, open(out, "w"), indent=1)

"""How the prior's ranking after adaptation depends on the test-time step: one SGD step of
c x eta (c in SCALES) or several steps of eta, on the K transitions that led to each of the 72
held-out random-action states (seeds 0-2), the same sequences for every setting.

    PYTHONPATH=. python docs/results/locomotion/session45/step_scan.py ENV FAMILY HORIZON OUT.json
"""
import json
import sys

import numpy as np

import tasks
from mole_cli.diagnostics.ranking import held_out_states_with_recent, state_correlations
from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.learning.maml import adapt
from mole_cli.report.intervals import bootstrap_mean

SCALES = (0.3, 1.0, 3.0, 10.0)
STEPS = (2, 5)
env_name, family, horizon, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
env = tasks.ENVS[env_name].make(family)
prior, model, meta = load_model(f"mole_cli/priors/{env_name}-{family}/prior.safetensors")
trained = training_settings(meta)
eta, k = trained["inner_lr"], trained["k"]
drawn = [d for s in (0, 1, 2) for d in held_out_states_with_recent(env, 24, s, k)]
states = [s for s, _ in drawn]


def steps_of(lr, n):
    out = []
    for _, recent in drawn:
        p = prior
        for _ in range(n):
            p = adapt(model, p, recent, lr)
        out.append(p)
    return out


settings = {"none": prior, **{f"1 x {c:g} eta": steps_of(c * eta, 1) for c in SCALES},
            **{f"{n} x eta": steps_of(eta, n) for n in STEPS}}
rows = []
for name, params in settings.items():
    corr = np.asarray(state_correlations(env, model, params, horizon=horizon, seed=0, states=states))
    ci = bootstrap_mean(corr[np.isfinite(corr)])
    rows.append(dict(env=env_name, family=family, eta=eta, setting=name, spearman=ci.mean, lo=ci.lo, hi=ci.hi))
    print(json.dumps(rows[-1]), flush=True)
json.dump(rows, open(out, "w"), indent=1)

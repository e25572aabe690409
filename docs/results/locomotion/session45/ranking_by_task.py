"""Which held-out states does the malfunction plain model fail to rank from, and does one adapt
step on that rollout's own recent transitions rank them better?

The same 72 random-action states as the pooled ranking (held-out seeds 0-2, 24 each), with the K
transitions that led to each (``diagnostics.ranking.held_out_states_with_recent``). Per state: its task (one actuator reversed, or scaled by U(0.05, 2)), and the Spearman of
predicted vs true H-step progress (256 uniform random sequences, the same for every model) for the
plain model, the plain model after its online step, the prior unadapted and the prior after its
one inner step (η, K from the prior's file) on the K transitions that led to the state.

    PYTHONPATH=. python docs/results/locomotion/session45/ranking_by_task.py ENV FAMILY HORIZON OUT.json
"""
import json
import sys

import numpy as np

import tasks
from mole_cli.diagnostics.ranking import held_out_states_with_recent, state_correlations
from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.learning.maml import adapt
from mole_cli.online.methods import PLAIN_ONLINE_LR
from mole_cli.report.intervals import bootstrap_mean

env_name, family, horizon, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
root = f"mole_cli/priors/{env_name}-{family}"
env = tasks.ENVS[env_name].make(family)
plain, plain_model, _ = load_model(f"{root}/mbrl.safetensors", expect_env=env_name, expect_family=family)
prior, prior_model, meta = load_model(f"{root}/prior.safetensors", expect_env=env_name, expect_family=family)
trained = training_settings(meta)
k, eta = trained["k"], trained["inner_lr"]


def kind(task) -> str:
    if "action_scale" not in task.perturbation:
        return "other"
    scale = np.asarray(task.perturbation["action_scale"])
    return "reversed" if scale.min() < 0 else ("weak" if scale.min() < 0.5 else "scaled")


rows = []
for seed in (0, 1, 2):
    for i, (st, support) in enumerate(held_out_states_with_recent(env, 24, seed, k)):
        models = {
            "plain": (plain_model, plain),
            "plain_step": (plain_model, adapt(plain_model, plain, support, PLAIN_ONLINE_LR)),
            "prior": (prior_model, prior),
            "prior_step": (prior_model, adapt(prior_model, prior, support, eta)),
        }
        row = dict(seed=seed, state=i, kind=kind(st[2]))
        for name, (mdl, p) in models.items():
            row[name] = state_correlations(env, mdl, p, horizon=horizon, seed=1000 * seed + i, states=[st])[0]
        rows.append(row)
        print(json.dumps({kk: (round(v, 3) if isinstance(v, float) else v) for kk, v in row.items() }), flush=True)

summary = {}
for group in ("all", "reversed", "scaled", "weak", "other"):
    sel = [r for r in rows if group == "all" or r["kind"] == group]
    if not sel:
        continue
    summary[group] = {"states": len(sel)}
    for name in ("plain", "plain_step", "prior", "prior_step"):
        v = np.asarray([r[name] for r in sel])
        v = v[np.isfinite(v)]
        ci = bootstrap_mean(v)
        summary[group][name] = dict(mean=ci.mean, lo=ci.lo, hi=ci.hi)
print(json.dumps(summary, indent=1))
json.dump(dict(env=env_name, family=family, horizon=horizon, k=k, inner_lr=eta, rows=rows, summary=summary), open(out, "w"), indent=1)

"""The plain malfunction model told the task: is the unknown motor polarity what caps its ranking?

The malfunction acts on the command: ctrl = clip(m ⊙ a, -1, 1) with m the task's per-actuator
factors. Fed the command the motors actually receive, clip(m ⊙ a, -1, 1), instead of a, the
same plain model predicts with the task known, no retraining. Ranked on the 72 held-out states of
``ranking_by_task.py`` (held-out seeds 0-2, 256 uniform random sequences, H = 5), grouped by
task kind, against the same model given the raw command.

    PYTHONPATH=. python docs/results/locomotion/session45/told_task.py OUT.json
"""
import json
import sys

import numpy as np
import torch

import tasks
from mole_cli.diagnostics.ranking import held_out_states, state_correlations
from mole_cli.io.checkpoint import load_model
from mole_cli.report.intervals import bootstrap_mean

out = sys.argv[1]
env = tasks.ENVS["cheetah"].make("malfunction")
plain, model, _ = load_model("mole_cli/priors/cheetah-malfunction/mbrl.safetensors")


class Told:
    """The plain model on the motors' actual command; params are (network, task factors)."""

    def predict(self, params, s, a):
        net, scale = params
        return model.predict(net, s, torch.clamp(a * scale, -1.0, 1.0))


def kind(task) -> str:
    scale = np.asarray(task.perturbation["action_scale"])
    return "reversed" if scale.min() < 0 else ("weak" if scale.min() < 0.5 else "scaled")


states = [s for seed in (0, 1, 2) for s in held_out_states(env, 24, seed)]
kinds = [kind(t) for _, _, t in states]
raw = state_correlations(env, model, plain, horizon=5, seed=0, states=states)
told = state_correlations(env, Told(), [(plain, torch.as_tensor(t.perturbation["action_scale"], dtype=torch.float32))
                                        for _, _, t in states], horizon=5, seed=0, states=states)
summary = {}
for group in ("all", "reversed", "scaled", "weak"):
    sel = [i for i, k in enumerate(kinds) if group == "all" or k == group]
    summary[group] = {"states": len(sel)}
    for name, v in (("raw command", raw), ("told the task", told)):
        v = np.asarray([v[i] for i in sel])
        ci = bootstrap_mean(v[np.isfinite(v)])
        summary[group][name] = dict(mean=ci.mean, lo=ci.lo, hi=ci.hi)
    print(group, json.dumps({k: (round(v["mean"], 3), round(v["lo"], 3), round(v["hi"], 3)) if isinstance(v, dict) else v
                             for k, v in summary[group].items()}), flush=True)
json.dump(dict(kinds=kinds, raw=raw, told=told, summary=summary), open(out, "w"), indent=1)

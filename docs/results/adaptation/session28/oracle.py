"""Prequential one-step loss of continued adaptation with one parameter set per true task (known
switches), against one set for all: what perfect task matching could buy the crawler's model."""
import sys, numpy as np, torch
from mole_cli.diagnostics.detection import load_stream
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.transitions import Transitions
from mole_cli.learning import functional as fn
torch.set_num_threads(1)
params, model, meta = load_model("mole_cli/priors/crawler-cripple/prior.safetensors")
K = 64
for run in sys.argv[1:]:
    obs, act, names = load_stream(run)
    for clip in (None, 3.0):
        single = fn.clone_params(params)
        per_task = {}
        idx = {}
        e1, e2, e0 = [], [], []
        for t in range(len(obs) - 1):
            one = Transitions(*(torch.as_tensor(a[None]) for a in (obs[t], act[t], obs[t + 1])))
            task = names[t]
            comp = per_task.setdefault(task, fn.clone_params(params))
            with torch.no_grad():
                e1.append(float(model.loss(single, one))); e2.append(float(model.loss(comp, one)))
                e0.append(float(model.loss(params, one)))
            idx.setdefault(task, []).append(t)
            own = idx[task][-K:]
            win = Transitions(*(torch.as_tensor(x) for x in (obs[own], act[own], obs[[i + 1 for i in own]])))
            last = Transitions(*(torch.as_tensor(x) for x in (obs[max(0, t - K + 1):t + 1], act[max(0, t - K + 1):t + 1], obs[max(1, t - K + 2):t + 2])))
            single = fn.sgd_step(model.loss, single, last, 0.01, max_norm=clip)
            per_task[task] = fn.sgd_step(model.loss, comp, win, 0.01, max_norm=clip)
        e0, e1, e2 = map(np.array, (e0, e1, e2))
        lab = np.array(names[:-1])
        for name in ("normal", "crippled"):
            s = lab == name
            print(f"{run.split('/')[-1]} clip {clip} {name}: prior {e0[s].mean():.3f}  continued {e1[s].mean():.3f}  oracle-per-task {e2[s].mean():.3f}"
                  f"   (medians {np.median(e0[s]):.3f} {np.median(e1[s]):.3f} {np.median(e2[s]):.3f})", flush=True)

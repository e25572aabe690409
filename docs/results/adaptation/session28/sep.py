"""How separable are the crawler's normal and crippled tasks for the prior's adapted models?"""
import sys
import numpy as np, torch
from mole_cli.diagnostics.detection import load_stream
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.transitions import Transitions
from mole_cli.learning import functional as fn
torch.set_num_threads(1)
params, model, meta = load_model("mole_cli/priors/crawler-cripple/prior.safetensors")
obs, act, names = load_stream(sys.argv[1])
def tr(a, b):
    return Transitions(*(torch.as_tensor(x) for x in (obs[a:b], act[a:b], obs[a + 1:b + 1])))
def per_step(p, a, b):
    with torch.no_grad():
        return np.array([float(model.loss(p, tr(t, t + 1))) for t in range(a, b)])
for steps, clip in ((1, None), (1, 3.0), (10, None), (10, 3.0)):
    res = {}
    for seg, start in (("N", 300), ("C", 800), ("N2", 1300), ("C2", 1800)):
        p = params
        for _ in range(steps):
            p = fn.sgd_step(model.loss, p, tr(start, start + 64), 0.01, max_norm=clip)
        res[seg] = p
    rows = []
    for name, p in res.items():
        ev = {seg: per_step(p, s + 64, s + 164) for seg, s in (("N", 300), ("C", 800), ("N2", 1300), ("C2", 1800))}
        rows.append(f"{name}: " + " ".join(f"{k} mean {v.mean():.3f} med {np.median(v):.3f}" for k, v in ev.items()))
    ev0 = {seg: per_step(params, s + 64, s + 164) for seg, s in (("N", 300), ("C", 800), ("N2", 1300), ("C2", 1800))}
    print(f"steps {steps} clip {clip}")
    print("  prior: " + " ".join(f"{k} mean {v.mean():.3f} med {np.median(v):.3f}" for k, v in ev0.items()))
    for r in rows:
        print("  adapted on " + r)

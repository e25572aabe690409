"""Per-step error of continued (clipped at 3) and of the unadapted prior around the first switch of a recorded crawler trial (python errs.py RUN_DIR)."""
import sys, numpy as np, torch
from mole_cli.diagnostics.detection import load_stream
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.transitions import Transitions
from mole_cli.planning.agent import make_agent
torch.set_num_threads(1)
params, model, meta = load_model("mole_cli/priors/crawler-cripple/prior.safetensors")
obs, act, names = load_stream(sys.argv[1])
agent = make_agent(model, params, "continued", -np.ones(12), np.ones(12), seed=0, k=64, lr=0.01, max_grad_norm=3.0)
err, err0 = [], []
for t in range(len(obs) - 1):
    one = Transitions(*(torch.as_tensor(a[None]) for a in (obs[t], act[t], obs[t + 1])))
    with torch.no_grad():
        err.append(float(model.loss(agent.method.params_for_planning(), one)))
        err0.append(float(model.loss(params, one)))
    agent.observe(obs[t], act[t], obs[t + 1])
err, err0 = np.array(err), np.array(err0)
for a in range(400, 800, 20):
    print(a, f"continued mean {err[a:a+20].mean():.3f} med {np.median(err[a:a+20]):.3f}   prior mean {err0[a:a+20].mean():.3f} med {np.median(err0[a:a+20]):.3f}")
np.save("/work/cal/errs.npy", np.stack([err, err0]))

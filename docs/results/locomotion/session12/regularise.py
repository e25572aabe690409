"""Exploration: the plain model memorises (train 0.015 vs held-out 0.26). Held-out loss per epoch
from scratch under weight decay, keeping the best epoch's parameters for `rank_reg.py`.

    python regularise.py ENV FAMILY RUN_DIR OUT.json [all|base]

``base``: only the 3x500 model without weight decay (what the crawler and terrain rows ran).
"""
import glob, json, sys, time, math
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params, ModelConfig
from mole_cli.learning.transitions import Transitions
torch.set_num_threads(1)
env_name, family, run, out = sys.argv[1:5]
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
train, val = load("train").all_transitions(), load("val").all_transitions()
_, shipped, _ = load_model(f"{run}/mbrl.safetensors")
def fit(hidden, wd, epochs, seed=0, lr=1e-3, bs=512):
    cfg = ModelConfig.from_dict({**shipped.config.to_dict(), "hidden_sizes": list(hidden)})
    model = DynamicsModel(cfg, Normaliser.fit(train, cfg))
    gen = torch.Generator().manual_seed(seed)
    theta = {k: v.clone().requires_grad_(True) for k, v in init_params(cfg, gen).items()}
    decay = [v for k, v in theta.items() if k.endswith("weight")]
    rest = [v for k, v in theta.items() if not k.endswith("weight")]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": wd}, {"params": rest, "weight_decay": 0.0}], lr=lr)
    curve, best = [], (float("inf"), None, 0)
    n = len(train)
    for e in range(epochs):
        order = torch.randperm(n, generator=gen)
        for st in range(0, n, bs):
            idx = order[st:st + bs]
            loss = model.loss(theta, Transitions(train.obs[idx], train.action[idx], train.next_obs[idx]))
            opt.zero_grad(); loss.backward(); opt.step()
        with torch.no_grad():
            vl = float(model.loss(theta, val)); tl = float(model.loss(theta, train[:5000]))
        curve.append((tl, vl))
        if vl < best[0]:
            best = (vl, {k: v.detach().clone() for k, v in theta.items()}, e + 1)
    return model, best, curve
res = []
configs = [((500, 500, 500), wd) for wd in (0.0, 1e-3, 1e-2, 1e-1)]
if (sys.argv[5] if len(sys.argv) > 5 else "all") == "base":
    configs = configs[:1]
for hidden, wd in configs:
    t = time.time()
    model, best, curve = fit(hidden, wd, 40)
    row = dict(hidden=hidden, wd=wd, best_val=best[0], best_epoch=best[2], final_train=curve[-1][0], final_val=curve[-1][1],
               curve=[round(v, 4) for _, v in curve], secs=time.time() - t)
    res.append(row); print(json.dumps({k: v for k, v in row.items() if k != "curve"}), flush=True)
    torch.save(dict(params=best[1], hidden=hidden, wd=wd), out.replace(".json", f"-{'x'.join(map(str, hidden))}-wd{wd}.pt"))
    json.dump(res, open(out, "w"), indent=1)

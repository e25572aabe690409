"""Exploration: how much of the plain model's held-out error is task ambiguity?  The same 3x500
plain model, with and without the rollout's true task parameters as extra inputs (an oracle of
the task, not something a method has), trained on the shipped run's data with best-val epochs."""
import dataclasses, glob, json, sys, time
import numpy as np, torch
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.transitions import Transitions

run, out = sys.argv[1:3]
torch.set_num_threads(int(sys.argv[3]) if len(sys.argv) > 3 else 1)
epochs = 40
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
def with_params(buf):
    obs, act, nxt = [], [], []
    for r in buf.rollouts:
        p = torch.as_tensor(np.asarray(r.extras["task_params"], dtype=np.float32))
        obs.append(r.obs[:-1]); nxt.append(r.obs[1:]); act.append(torch.cat([r.action, p], -1))
    return Transitions(torch.cat(obs), torch.cat(act), torch.cat(nxt))
train, val = load("train"), load("val")
_, shipped, _ = load_model(f"{run}/mbrl.safetensors")
rows = []
for name, tr, va, cfg in (
    ("no task input", train.all_transitions(), val.all_transitions(), shipped.config),
    ("true task parameters as input", with_params(train), with_params(val),
     dataclasses.replace(shipped.config, action_dim=shipped.config.action_dim + train.rollouts[0].extras["task_params"].shape[1])),
):
    model = DynamicsModel(cfg, Normaliser.fit(tr, cfg))
    gen = torch.Generator().manual_seed(0)
    t = time.time()
    res = train_supervised(model, init_params(cfg, gen), tr, epochs, 512, gen, val=va, select="best-val")
    with torch.no_grad():
        row = dict(variant=name, train_mse=float(model.loss(res.params, tr)), val_mse=float(model.loss(res.params, va)),
                   selected_epoch=res.selected_epoch, last_epoch_val=res.history[-1].val_loss, seconds=time.time() - t)
    rows.append(row); print(json.dumps(row), flush=True)
    json.dump(rows, open(out, "w"), indent=1)

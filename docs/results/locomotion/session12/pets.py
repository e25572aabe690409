"""Exploration: an ensemble of 5 plain models with a disagreement penalty in the planner's score
(PETS-style pessimism): does the planner stop exploiting what the models do not know?"""
import glob, json, sys, time
from dataclasses import asdict
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.learning.fit import train_supervised
from mole_cli.planning.forward import PlanningForward
from mole_cli.planning.planner import planner_config, make_planner
from mole_cli.config import DEFAULT_PLANNER
from mole_cli.diagnostics.locomotion import run_episode
torch.set_num_threads(1)
env_name, family, run, out = sys.argv[1:5]
lams = [float(x) for x in sys.argv[5].split(",")]
steps = int(sys.argv[6]); n_models = int(sys.argv[7]); epochs = int(sys.argv[8])
seeds = [int(x) for x in sys.argv[9].split(",")] if len(sys.argv) > 9 else [0]
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b.all_transitions()
train, val = load("train"), load("val")
_, shipped, _ = load_model(f"{run}/mbrl.safetensors")
model = DynamicsModel(shipped.config, Normaliser.fit(train, shipped.config))
ens = []
for i in range(n_models):
    gen = torch.Generator().manual_seed(100 + i)
    ens.append(train_supervised(model, init_params(model.config, gen), train, epochs, 512, gen, val=val).params)
    print(f"model {i}: held-out {float(model.loss(ens[-1], val)):.4f}", flush=True)
fwd = PlanningForward(model)
std = model.normaliser.out_std
rows = []
for lam in lams:
  for seed in seeds:
    env = tasks.ENVS[env_name].make(family, "flat" if family == "slopes" else "normal", max_steps=steps)
    planner = make_planner(planner_config(DEFAULT_PLANNER, precision="bf16"), env.action_space.low, env.action_space.high, seed=seed)
    spread = {}
    def act(obs):
        preds = [fwd.bind(p, "bf16") for p in ens]
        def predict(o, a):
            outs = torch.stack([f(o, a) for f in preds])  # (E, N, S)
            mean = outs.mean(0)
            # disagreement: mean over state dims of the ensemble std of Δs, in normalised units
            spread["last"] = (outs.std(0) / std).mean(-1)
            return mean
        score = env.score_fn("shaped")
        def reward(o, a, n):
            return score(o, a, n) - lam * spread["last"]
        return planner.plan(predict, reward, torch.as_tensor(obs, dtype=torch.float32)).action.numpy()
    st = asdict(run_episode(env, act, steps, seed, f"ensemble{n_models}:lam{lam}"))
    row = dict(lam=lam, seed=seed, **{k: st[k] for k in ("ret", "speed", "upright", "wall_s")})
    rows.append(row); print(json.dumps(row), flush=True)
    json.dump(rows, open(out, "w"), indent=1)

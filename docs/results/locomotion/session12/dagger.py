"""Exploration: does the plain model plan better once it is trained on data its own planner
collects (the MBRL baseline's own loop), not only on the k-shot prior's data?"""
import glob, json, sys, time
from pathlib import Path
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model, save_model, user_metadata
from mole_cli.learning.model import DynamicsModel, Normaliser
from mole_cli.learning.fit import train_supervised
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER
from mole_cli.stages.rollouts import collect, AgentPolicy
from mole_cli.diagnostics.locomotion import model_episode
from dataclasses import asdict
torch.set_num_threads(1)
env_name, family, run, outdir = sys.argv[1], sys.argv[2], sys.argv[3], Path(sys.argv[4])
rounds = int(sys.argv[5]) if len(sys.argv) > 5 else 4
outdir.mkdir(parents=True, exist_ok=True)
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
train, val = load("train"), load("val")
params, model, meta = load_model(f"{run}/mbrl.safetensors")
env = tasks.ENVS[env_name].make(family)
sched = "flat" if family == "slopes" else "normal"
rows = []
def evaluate(r, p, m):
    path = outdir / f"mbrl-round{r}.safetensors"
    save_model(path, p, m, user_metadata(meta) | {"iteration": str(r)})
    st = asdict(model_episode(env_name, family, sched, path, 1000, 0, None, 10, "shaped", "bf16", DEFAULT_PLANNER, {}))
    with torch.no_grad():
        vl = float(m.loss(p, val.all_transitions()))
    row = dict(round=r, data=len(train), val_1step=vl, **{k: st[k] for k in ("ret", "speed", "upright")})
    rows.append(row); print(json.dumps(row), flush=True)
    json.dump(rows, open(outdir / "dagger.json", "w"), indent=1)
evaluate(0, params, model)
for r in range(1, rounds + 1):
    t = time.time()
    def make_policy():
        agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=1000 + r,
                           planner=planner_config(DEFAULT_PLANNER, precision="bf16"))
        return AgentPolicy(agent, "shaped"), agent.observe
    new, rets = collect(env, 8, 300, 77, stream=100 + r, make_policy=make_policy, iteration=100 + r)
    train.extend(new)
    model = DynamicsModel(model.config, Normaliser.fit(train.all_transitions(), model.config))
    gen = torch.Generator().manual_seed(r)
    params = train_supervised(model, params, train.all_transitions(), 20, 512, gen, lr=1e-3).params
    print(f"round {r}: collected returns {np.round(rets,1).tolist()} in {time.time()-t:.0f} s", flush=True)
    evaluate(r, params, model)

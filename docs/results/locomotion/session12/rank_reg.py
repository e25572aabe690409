"""Ranking (random / own-planner states) and a closed-loop episode for regularised plain models."""
import glob, json, sys, time, math
from dataclasses import asdict
from pathlib import Path
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model, save_model, user_metadata
from mole_cli.learning.model import DynamicsModel, Normaliser, ModelConfig
from mole_cli.diagnostics.locomotion import ranking_correlation, model_episode
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER
torch.set_num_threads(1)
env_name, family, run, out = sys.argv[1:5]
pts = sys.argv[5:]
bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/train-iter*.parquet"))]
b = bufs[0]
for o in bufs[1:]: b.extend(o)
train = b.all_transitions()
sp, shipped, meta = load_model(f"{run}/mbrl.safetensors")
env = tasks.ENVS[env_name].make(family)
sched = "flat" if family == "slopes" else "normal"
rows = []
for pt in ["shipped"] + pts:
    if pt == "shipped":
        params, model, path = sp, shipped, Path(f"{run}/mbrl.safetensors")
    else:
        d = torch.load(pt)
        cfg = ModelConfig.from_dict({**shipped.config.to_dict(), "hidden_sizes": list(d["hidden"])})
        model, params = DynamicsModel(cfg, Normaliser.fit(train, cfg)), d["params"]
        path = Path(pt.replace(".pt", ".safetensors"))
        save_model(path, params, model, user_metadata(meta))
    agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                       planner=planner_config(DEFAULT_PLANNER, precision="bf16"))
    r_rand = ranking_correlation(env, model, params, seed=0)
    r_mpc = ranking_correlation(env, model, params, seed=0, policy=lambda o: agent.act(o, env.score_fn()).action)
    eps = [asdict(model_episode(env_name, family, sched, path, 1000, s, None, 10, "shaped", "bf16", DEFAULT_PLANNER, {})) for s in (0, 1)]
    row = dict(model=pt, spearman_random=r_rand, spearman_mpc=r_mpc, ret=[e["ret"] for e in eps],
               speed=[e["speed"] for e in eps], upright=[e["upright"] for e in eps])
    rows.append(row); print(json.dumps(row), flush=True)
    json.dump(rows, open(out, "w"), indent=1)

"""Crawler: a plain model fit on an H-step open-loop loss (errors of the model's own rollout against
the recorded states, each step's error in the one-step target's units, weighted 1/h) instead of the
one-step loss.  Data: the shipped crawler run's on-policy rollouts, optionally + AR(1) random rollouts.
Reports held-out one-step MSE, H-step error, ranking (random / shipped-planner states), closed loop."""
import glob, json, sys, time
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model, save_model, user_metadata
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.learning.transitions import Transitions
from mole_cli.stages.rollouts import collect
from mole_cli.diagnostics.locomotion import ranking_correlation, model_episode
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config

torch.set_num_threads(1)
run = "runs/priors-full/crawler-cripple"
variant, epochs, H, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
train, val = load("train"), load("val")
shipped_params, shipped, smeta = load_model(f"{run}/mbrl.safetensors")
env = tasks.ENVS["crawler"].make("cripple")
if variant == "ar1":
    beta, std, seeds = 0.95, 0.6, iter(range(10_000))
    def make_policy():
        rng = np.random.default_rng(9000 + next(seeds)); st = {"a": np.zeros(env.action_space.shape[0])}
        def policy(e, obs):
            st["a"] = beta * st["a"] + np.sqrt(1 - beta ** 2) * rng.normal(0, std, st["a"].shape)
            return np.clip(st["a"], -1, 1)
        return policy, None
    extra, _ = collect(env, 86_400 // 300, 300, seed=778, stream=6, make_policy=make_policy)
    train.extend(extra)
def windows(buf):
    S, A = [], []
    for r in buf.rollouts:
        T = r.action.shape[0]
        for t in range(0, T - H + 1):
            S.append(r.obs[t:t + H + 1]); A.append(r.action[t:t + H])
    return torch.stack(S), torch.stack(A)
trS, trA = windows(train); vaS, vaA = windows(val)
flat = train.all_transitions(); valT = val.all_transitions()
model = DynamicsModel(shipped.config, Normaliser.fit(flat, shipped.config))
gen = torch.Generator().manual_seed(0)
theta = {k: v.clone().requires_grad_(True) for k, v in init_params(model.config, gen).items()}
opt = torch.optim.Adam(list(theta.values()), lr=1e-3)
w = 1.0 / torch.arange(1, H + 1, dtype=torch.float32); w = w / w.sum()
def ms_loss(p, S, A):
    s = S[:, 0]; tot = 0.0
    for h in range(H):
        s = model.predict(p, s, A[:, h])
        e = (model.normaliser.normalise_target(s - S[:, h + 1]) - model.normaliser.normalise_target(torch.zeros_like(s))).square().mean()
        tot = tot + w[h] * e
    return tot
best = (float("inf"), -1, None); t0 = time.time()
for ep in range(epochs):
    order = torch.randperm(len(trS), generator=gen)
    for i in range(0, len(order), 512):
        idx = order[i:i + 512]
        loss = ms_loss(theta, trS[idx], trA[idx]); opt.zero_grad(); loss.backward(); opt.step()
    with torch.no_grad():
        vl = float(ms_loss(theta, vaS, vaA))
    print(json.dumps(dict(epoch=ep + 1, val_ms=vl, s=round(time.time() - t0))), flush=True)
    if vl < best[0]: best = (vl, ep + 1, {k: v.detach().clone() for k, v in theta.items()})
p = best[2]
with torch.no_grad(): v1 = float(model.loss(p, valT))
agent = make_agent(shipped, shipped_params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                   planner=planner_config("cem", precision="bf16"))
own = lambda o: agent.act(o, env.score_fn()).action
row = dict(variant=variant, H=H, epochs=epochs, selected=best[1], val_ms=best[0], val_1step=v1,
           rank_random=ranking_correlation(env, model, p, seed=0),
           rank_shipped_planner=ranking_correlation(env, model, p, seed=0, policy=own), train_s=time.time() - t0)
print(json.dumps(row), flush=True)
path = out + ".safetensors"
save_model(path, p, model, user_metadata(smeta) | {"kind": "mbrl"})
from pathlib import Path
for seed in (0, 1):
    st = model_episode("crawler", "cripple", "normal", Path(path), 1000, seed, precision="bf16")
    print(json.dumps(st.__dict__), flush=True)

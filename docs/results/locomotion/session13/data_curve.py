"""Exploration: is the plain model's memorisation a data-amount problem?  Held-out one-step MSE and
ranking (Spearman of predicted vs true 10-step progress, 24 states x 256 sequences) against the amount
of on-policy data, and with random-action data added (random data costs only simulation)."""
import glob, json, sys, time
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model, save_model, user_metadata
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.transitions import Transitions
from mole_cli.stages.rollouts import collect
from mole_cli.diagnostics.locomotion import ranking_correlation
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER

env_name, family, run, out = sys.argv[1:5]
variants = sys.argv[5].split(",")
torch.set_num_threads(int(sys.argv[6]) if len(sys.argv) > 6 else 1)
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
train, val = load("train"), load("val")
valT = val.all_transitions()
shipped_params, shipped, smeta = load_model(f"{run}/mbrl.safetensors")
env = tasks.ENVS[env_name].make(family)
agent = make_agent(shipped, shipped_params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                   planner=planner_config(DEFAULT_PLANNER, precision="bf16"))
own = lambda o: agent.act(o, env.score_fn()).action
rows = []
random_cache = {}
def random_data(n):
    if n not in random_cache:
        buf, _ = collect(env, n // 300, 300, seed=777, stream=5)
        random_cache[n] = buf.all_transitions()
    return random_cache[n]
def ar1_data(n, beta=0.95, std=0.6):
    """Random actions with time correlation: a_t = beta a_{t-1} + sqrt(1 - beta^2) N(0, std^2), clipped."""
    key = ("ar1", n, beta)
    if key not in random_cache:
        seeds = iter(range(10_000))
        def make_policy():
            rng = np.random.default_rng(9000 + next(seeds))
            state = {"a": np.zeros(env.action_space.shape[0])}
            def policy(e, obs):
                state["a"] = beta * state["a"] + np.sqrt(1 - beta ** 2) * rng.normal(0, std, state["a"].shape)
                return np.clip(state["a"], -1, 1)
            return policy, None
        buf, _ = collect(env, n // 300, 300, seed=778, stream=6, make_policy=make_policy)
        random_cache[key] = buf.all_transitions()
    return random_cache[key]
def subset(frac):
    n = len(train.rollouts)
    keep = np.random.default_rng(3).permutation(n)[: max(1, int(round(frac * n)))]
    b = RolloutBuffer(train.obs_dim, train.action_dim)
    for i in sorted(keep):
        r = train.rollouts[i]
        b.add(r.obs, r.action, list(r.tasks))
    return b.all_transitions()
for v in variants:
    kind, amount, *ep = v.split(":")
    if kind == "onpol":
        data = subset(float(amount))
    elif kind == "rand":  # all on-policy + random
        data = Transitions.cat([train.all_transitions(), random_data(int(amount))])
    elif kind == "ar1":  # all on-policy + time-correlated random actions
        data = Transitions.cat([train.all_transitions(), ar1_data(int(amount))])
    elif kind == "randonly":
        data = random_data(int(amount))
    n = len(data)
    epochs = int(ep[0]) if ep else max(8, int(round(40 * 28800 / n)))
    model = DynamicsModel(shipped.config, Normaliser.fit(data, shipped.config))
    gen = torch.Generator().manual_seed(0)
    t = time.time()
    res = train_supervised(model, init_params(model.config, gen), data, epochs, 512, gen, val=valT, select="best-val")
    secs = time.time() - t
    p = res.params
    with torch.no_grad():
        vl = float(model.loss(p, valT)); tl = float(model.loss(p, data))
    r_rand = ranking_correlation(env, model, p, seed=0)
    r_own = ranking_correlation(env, model, p, seed=0, policy=own)
    row = dict(variant=v, transitions=n, epochs=epochs, selected_epoch=res.selected_epoch, train_mse=tl, val_mse=vl,
               spearman_random=r_rand, spearman_shipped_planner=r_own, train_s=secs)
    rows.append(row); print(json.dumps(row), flush=True)
    json.dump(rows, open(out, "w"), indent=1)
    save_model(f"{out[:-5]}-{v.replace(':','_')}.safetensors", p, model, user_metadata(smeta) | {"kind": "mbrl"})

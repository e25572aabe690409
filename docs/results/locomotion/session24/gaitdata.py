"""Crawler: plain 3x500 model on random + noisy tripod-gait data; ranking and closed loop.
gaitdata.py NAME RANDOM_ROLLOUTS GAIT_ROLLOUTS EPOCHS STEPS SEEDS"""
import sys, json, time, math
from dataclasses import asdict
import numpy as np, torch
import tasks, tasks.crawler as C
from mole_cli.diagnostics import locomotion as L
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.stages.models import model_config_for
from mole_cli.stages.rollouts import collect
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config

torch.set_num_threads(1)
name = sys.argv[1]
n_rand, n_gait, epochs, steps, seeds = (int(x) for x in sys.argv[2:7])
LEFT = [i for i, j in enumerate(C.JOINT_NAMES) if j.startswith("L") and j.endswith("hip")]

def gait_policy_factory(seed):
    rng = np.random.default_rng(seed)
    def make():
        period = int(rng.integers(10, 61)); swing = rng.uniform(0.3, 1.0); lift = rng.uniform(0.3, 1.0)
        noise = rng.uniform(0.0, 0.5); turn = rng.uniform(-0.5, 0.5); t0 = int(rng.integers(0, period))
        state = {"t": t0}
        def policy(env, obs):
            a = C.tripod_gait(state["t"], period, lift, swing)
            a[LEFT] *= 1 + turn
            a[[i + 6 for i in LEFT]] *= 1 - turn
            state["t"] += 1
            return np.clip(a + noise * rng.standard_normal(a.shape), -1, 1)
        return policy, None
    return make

t0 = time.time()
env = tasks.ENVS["crawler"].make("cripple")
parts, vparts = [], []
if n_rand:
    parts.append(collect(env, n_rand, 300, 0, stream=0, label="rand")[0])
    vparts.append(collect(env, max(1, n_rand // 8), 300, 0, stream=1, label="vrand")[0])
if n_gait:
    parts.append(collect(env, n_gait, 300, 0, stream=2, make_policy=gait_policy_factory(2), label="gait")[0])
    vparts.append(collect(env, max(1, n_gait // 8), 300, 0, stream=3, make_policy=gait_policy_factory(3), label="vgait")[0])
train = parts[0]
for p in parts[1:]: train.extend(p)
val = vparts[0]
for p in vparts[1:]: val.extend(p)
mcfg = model_config_for(env, (500, 500, 500))
data = train.all_transitions()
model = DynamicsModel(mcfg, Normaliser.fit(data, mcfg))
gen = torch.Generator().manual_seed(0)
res = train_supervised(model, init_params(mcfg, gen), data, epochs, 512, gen, val=val.all_transitions(), select="best-val")
params = res.params
with torch.no_grad():
    vm = [float(model.loss(params, v.all_transitions())) for v in vparts]
torch.save(dict(params=params), f"/work/exp/s24/model-{name}.pt")
rho = L.ranking_correlation(env, model, params, seed=0)
gp = gait_policy_factory(9)()[0]
rho_g = L.ranking_correlation(env, model, params, seed=0, policy=lambda o: gp(env, o))
print(json.dumps(dict(name=name, transitions=len(data), val_mse=vm, spearman_random=rho, spearman_gait=rho_g,
                      train_s=round(time.time() - t0))), flush=True)
for seed in range(seeds):
    e = tasks.ENVS["crawler"].make("cripple", "normal", max_steps=steps)
    agent = make_agent(model, params, "mbrl", e.action_space.low, e.action_space.high, seed=seed,
                       planner=planner_config(L.DEFAULT_PLANNER, precision="fp32"))
    st = L.run_episode(e, lambda o: agent.act(o, e.score_fn("shaped")).action, steps, seed, name)
    print(json.dumps(dict(name=name, **asdict(st))), flush=True)

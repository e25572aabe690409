"""Does one adapt step on the ramp give the terrain models back their ranking there?

Usage: PYTHONPATH=. python docs/results/locomotion/session45/ramp_adapt.py SEED OUT.json

The trajectory of ``session44/ramp_ranking.py`` (the shipped plain model planning, CEM, never
adapted, on ``gentle``: 10 m of flat, then an 18 m ramp of 3.2°, 2000 steps, bf16), here with the
64 transitions that led to each visited state kept. From 24 states per region (the same picks as
that script), the Spearman of predicted vs true 5-step progress over 256 uniform random sequences
(the same sequences for every model) for: the plain model; the prior unadapted; the prior after its
one inner step (its eta, K = 64) on the transitions that led to the state; the same for the plain
model at its online step (0.01) and at the prior's eta.
"""

import json
import sys
from collections import deque

import mujoco
import numpy as np
import torch

import tasks
from mole_cli.config import working_horizon, working_planner
from mole_cli.diagnostics.ranking import state_correlations
from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.learning.maml import adapt
from mole_cli.learning.transitions import Transitions
from mole_cli.online.methods import PLAIN_ONLINE_LR
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.report.intervals import bootstrap_mean

seed, out = int(sys.argv[1]), sys.argv[2]
env = tasks.ENVS["cheetah"].make("slopes", "gentle", max_steps=2000)
root = "mole_cli/priors/cheetah-slopes"
plain, model, _ = load_model(f"{root}/mbrl.safetensors", expect_env="cheetah", expect_family="slopes")
prior, prior_model, meta = load_model(f"{root}/prior.safetensors", expect_env="cheetah", expect_family="slopes")
trained = training_settings(meta)
eta, k = trained["inner_lr"], trained["k"]
horizon = working_horizon("cheetah")
agent = make_agent(model, plain, "mbrl", env.action_space.low, env.action_space.high, seed=seed,
                   planner=planner_config(working_planner("cheetah"), horizon=horizon, precision="bf16"))
spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
obs, _ = env.reset(seed=seed)
visited, recent = [], deque(maxlen=k)
for t in range(2000):
    action = agent.act(obs, env.score_fn()).action
    nxt, *_ = env.step(action)
    recent.append((obs, np.asarray(action), nxt))
    obs = nxt
    state = np.empty(mujoco.mj_stateSize(env.model, spec))
    mujoco.mj_getState(env.model, env.data, state, spec)
    window = Transitions(*(torch.as_tensor(np.stack(x), dtype=torch.float32) for x in zip(*recent)))
    visited.append((env.forward_position(), (state, obs.copy(), env.task), window))
rng = np.random.default_rng(seed)
rows = []
print(f"seed {seed}: final x {visited[-1][0]:.2f} m, horizon {horizon}, eta {eta}, K {k}")
regions = (("flat start, 0-1.5 m (slow)", lambda x: x < 1.5), ("flat, 3-9 m", lambda x: 3.0 < x < 9.0),
           ("ramp, past 10.3 m", lambda x: x > 10.3))
for region, inside in regions:
    pool = [(s, w) for x, s, w in visited if inside(x)]
    picked = [pool[i] for i in sorted(rng.choice(len(pool), size=min(24, len(pool)), replace=False))]
    states = [s for s, _ in picked]
    models = {
        "plain": (model, plain),
        "plain, step 0.01": (model, [adapt(model, plain, w, PLAIN_ONLINE_LR) for _, w in picked]),
        f"plain, step {eta}": (model, [adapt(model, plain, w, eta) for _, w in picked]),
        "prior": (prior_model, prior),
        f"prior, step {eta}": (prior_model, [adapt(prior_model, prior, w, eta) for _, w in picked]),
    }
    for name, (mdl, p) in models.items():
        corr = np.asarray(state_correlations(env, mdl, p, horizon=horizon, seed=seed, states=states))
        ci = bootstrap_mean(corr[np.isfinite(corr)])
        rows.append(dict(seed=seed, region=region, states=len(picked), model=name, spearman=ci.mean, lo=ci.lo, hi=ci.hi))
        print(f"| {region} | {name} | {ci.mean:.3f} [{ci.lo:.3f}, {ci.hi:.3f}] |", flush=True)
json.dump(rows, open(out, "w"), indent=1)

"""Is the terrain models' lost ranking on the ramp the world height they are fed?

Usage: PYTHONPATH=. python docs/results/locomotion/session45/ramp_height.py SEED OUT.json

The cheetah's observation carries world heights (``rootz``, ``com_z``); the models see no terrain.
On ``gentle`` (10 m of flat, then an 18 m ramp of 3.2°) the robot on the ramp stands higher than
any flat-ground gait does. Here the shipped plain model ranks the same 24 ramp states and 256
sequences as ``session44/ramp_ranking.py`` (its own CEM trajectory, seed SEED) twice: fed the
observation as is, and fed heights measured from the ground under the torso at the state (the offset subtracted from ``rootz`` and ``com_z`` before every predicted step, added
back after it). On the flat the offset is zero and the two agree: the control.
"""

import json
import sys

import mujoco
import numpy as np
import torch

import tasks
from mole_cli.config import working_horizon, working_planner
from mole_cli.diagnostics.ranking import state_correlations
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.report.intervals import bootstrap_mean
from tasks.cheetah import OBS_NAMES

seed, out = int(sys.argv[1]), sys.argv[2]
env = tasks.ENVS["cheetah"].make("slopes", "gentle", max_steps=2000)
plain, model, _ = load_model("mole_cli/priors/cheetah-slopes/mbrl.safetensors", expect_env="cheetah", expect_family="slopes")
HEIGHTS = [OBS_NAMES.index("rootz"), OBS_NAMES.index("com_z")]
ROOT_X = OBS_NAMES.index("rootx")


class GroundRelative:
    """The plain model on heights above the ground at the state; params: (network, offset)."""

    def predict(self, params, s, a):
        net, h0 = params
        shift = torch.zeros(s.shape[-1], dtype=s.dtype)
        shift[HEIGHTS] = h0
        return model.predict(net, s - shift, a) + shift


horizon = working_horizon("cheetah")
agent = make_agent(model, plain, "mbrl", env.action_space.low, env.action_space.high, seed=seed,
                   planner=planner_config(working_planner("cheetah"), horizon=horizon, precision="bf16"))
spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
obs, _ = env.reset(seed=seed)
visited = []
for t in range(2000):
    obs, *_ = env.step(agent.act(obs, env.score_fn()).action)
    state = np.empty(mujoco.mj_stateSize(env.model, spec))
    mujoco.mj_getState(env.model, env.data, state, spec)
    visited.append((env.forward_position(), (state, obs.copy(), env.task)))
rng = np.random.default_rng(seed)
rows = []
print(f"seed {seed}: final x {visited[-1][0]:.2f} m, horizon {horizon}")
regions = (("flat start, 0-1.5 m (slow)", lambda x: x < 1.5), ("flat, 3-9 m", lambda x: 3.0 < x < 9.0),
           ("ramp, past 10.3 m", lambda x: x > 10.3))
for region, inside in regions:
    pool = [s for x, s in visited if inside(x)]
    picked = [pool[i] for i in sorted(rng.choice(len(pool), size=min(24, len(pool)), replace=False))]
    offsets = [float(env.height_at(float(o[ROOT_X]))) for _, o, _ in picked]
    raw = np.asarray(state_correlations(env, model, plain, horizon=horizon, seed=seed, states=picked))
    rel = np.asarray(state_correlations(env, GroundRelative(), [(plain, h) for h in offsets], horizon=horizon,
                                        seed=seed, states=picked))
    for name, corr in (("world heights (as trained)", raw), ("heights above the ground", rel)):
        ci = bootstrap_mean(corr[np.isfinite(corr)])
        rows.append(dict(seed=seed, region=region, states=len(picked), mean_offset_m=float(np.mean(offsets)),
                         model=name, spearman=ci.mean, lo=ci.lo, hi=ci.hi))
        print(f"| {region} | {np.mean(offsets):.3f} m | {name} | {ci.mean:.3f} [{ci.lo:.3f}, {ci.hi:.3f}] |", flush=True)
json.dump(rows, open(out, "w"), indent=1)

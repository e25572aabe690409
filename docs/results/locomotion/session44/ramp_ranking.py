"""Do the shipped terrain models rank action sequences worse on a gentle ramp than on the flat?

Usage: PYTHONPATH=. python docs/results/locomotion/session44/ramp_ranking.py [SEED]

The shipped plain model plans (CEM, the cheetah's horizon, never adapted: method ``mbrl``) on the
``gentle`` schedule (10 m of flat, then an 18 m ramp of 3.2°) for 2000 steps. From its own states,
24 on the flat (3 m < x < 9 m), 24 on the ramp (x > 10.3 m) and 24 from the start (x < 1.5 m,
slow as the stalled robot on the ramp is), the same ranking measurement as
``python -m mole_cli.diagnostics.locomotion ranking``: Spearman(predicted, true 5-step progress)
over 256 uniform random action sequences, the true progress from the simulator with the ramp.
"""

import sys

import mujoco
import numpy as np

import tasks
from mole_cli.config import working_horizon, working_planner
from mole_cli.diagnostics.locomotion import state_correlations
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.report.intervals import bootstrap_mean

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
env = tasks.ENVS["cheetah"].make("slopes", "gentle", max_steps=2000)
params, model, _ = load_model("mole_cli/priors/cheetah-slopes/mbrl.safetensors", expect_env="cheetah",
                              expect_family="slopes")
horizon = working_horizon("cheetah")
agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=seed,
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
print(f"seed {seed}: final x {visited[-1][0]:.2f} m, horizon {horizon}")
print("| region | states | Spearman, mean [95%] |\n|---|---|---|")
# The ramp's states are slow ones (the robot stalls there): the start, also slow, is the control.
regions = (("flat start, 0-1.5 m (slow)", lambda x: x < 1.5), ("flat, 3-9 m", lambda x: 3.0 < x < 9.0),
           ("ramp, past 10.3 m", lambda x: x > 10.3))
for region, inside in regions:
    pool = [s for x, s in visited if inside(x)]
    picked = [pool[i] for i in sorted(rng.choice(len(pool), size=min(24, len(pool)), replace=False))]
    corr = np.asarray(state_correlations(env, model, params, horizon=horizon, seed=seed, states=picked))
    ci = bootstrap_mean(corr[np.isfinite(corr)])
    print(f"| {region} | {len(picked)} of {len(pool)} | {ci.mean:.3f} [{ci.lo:.3f}, {ci.hi:.3f}] |")

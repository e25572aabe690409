"""Closed loop: the shipped terrain plain model planning on heights above the ground.

Usage: PYTHONPATH=. python docs/results/locomotion/session45/ground_heights_mpc.py SCHEDULE SEED HEIGHTS [STEPS]

HEIGHTS ``world``: the agent gets the observation as is (what every trial does). ``ground``: the
agent gets ``rootz`` and ``com_z`` measured from the ground under the torso (the terrain's height
at the torso's x subtracted), so the model rolls out from flat-ground heights; everything else
(reward, score, the trial's own record) is unchanged. Method ``mbrl`` (never adapted), CEM, the
cheetah's horizon, bf16. Prints one JSON row: return, final x, mean speed, upright share.
"""

import json
import sys
import time

import tasks
from mole_cli.config import working_horizon, working_planner
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from tasks.cheetah import OBS_NAMES

schedule, seed, heights = sys.argv[1], int(sys.argv[2]), sys.argv[3]
steps = int(sys.argv[4]) if len(sys.argv) > 4 else 2000
assert heights in ("world", "ground")
env = tasks.ENVS["cheetah"].make("slopes", schedule, max_steps=steps)
plain, model, _ = load_model("mole_cli/priors/cheetah-slopes/mbrl.safetensors", expect_env="cheetah", expect_family="slopes")
HEIGHTS = [OBS_NAMES.index("rootz"), OBS_NAMES.index("com_z")]
agent = make_agent(model, plain, "mbrl", env.action_space.low, env.action_space.high, seed=seed,
                   planner=planner_config(working_planner("cheetah"), horizon=working_horizon("cheetah"), precision="bf16"))
obs, _ = env.reset(seed=seed)
ret, upright, t0 = 0.0, 0, time.time()
for t in range(steps):
    seen = obs.copy()
    if heights == "ground":
        seen[HEIGHTS] -= float(env.height_at(env.forward_position()))
    obs, r, terminated, truncated, _ = env.step(agent.act(seen, env.score_fn()).action)
    ret += float(r)
    upright += bool(env.upright(obs))
    if terminated or truncated:
        break
row = dict(schedule=schedule, seed=seed, heights=heights, steps=t + 1, ret=ret, final_x=env.forward_position(),
           speed=env.forward_position() / ((t + 1) * env.control_dt), upright=upright / (t + 1), wall_s=time.time() - t0)
print(json.dumps(row), flush=True)

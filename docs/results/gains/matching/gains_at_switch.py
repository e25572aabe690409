"""Replays a recorded alternate500 trial through MOLe with the change-detecting mixture of
`gains.md` (session 21) and prints, every third step from LO to HI, the posterior, the planning
component, the mixture's events and each component's six actuator gains.

    python docs/results/gains/matching/gains_at_switch.py RUN_DIR LO HI
"""

import sys

import numpy as np
import torch

from mole_cli.diagnostics.detection import load_stream
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent

torch.set_num_threads(1)
obs, actions, tasks = load_stream(sys.argv[1])
lo, hi = int(sys.argv[2]), int(sys.argv[3])
params, model, _ = load_model("mole_cli/priors/cheetah-malfunction/prior.safetensors")
mixture = dict(max_components=5, score_window=4, active_rule="posterior", sigma2=1.0, crp_window=None,
               alpha=0.01, detector="cusum", proposal_steps=10)
agent = make_agent(model, params, "mole", -np.ones(6), np.ones(6), seed=0, k=16, lr=0.1, mixture=mixture,
                   adapt="gains", gain_lr=3.0)
for t in range(hi):
    agent.observe(obs[t], actions[t], obs[t + 1])
    step = agent.last_update
    if t >= lo and step is not None and (t % 3 == 0 or step.events or step.created):
        gains = [np.round(p["action_gain"].numpy(), 1).tolist() for p in agent.method.inner.mixture.components]
        print(t, tasks[t], f"pitch {obs[t][2]:.2f}", np.round(step.probs.numpy(), 2).tolist(), step.active,
              step.events, gains)

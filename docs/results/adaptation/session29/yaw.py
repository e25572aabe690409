"""What the crawler's models predict of the robot's turning, on transitions a trial recorded.

    python yaw.py TRIAL_DIR [TRIAL_DIR ...]

For every 10th step t >= K of each trial: the plain model (unadapted, as mbrl plans), the prior θ*
and the prior after one clipped step from θ* on the newest K transitions (as k-shot plans) roll the
recorded actions a_t..a_{t+H-1} forward from s_t, H = 10 (the planner's horizon). Printed: the mean
and RMS error of the predicted yaw change over those H steps against the recorded one (degrees; a
positive mean error: the model believes the robot turns more to the left than it does).
"""
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.learning.functional import sgd_step
from mole_cli.learning.transitions import Transitions
from tasks.crawler import OBS_NAMES

torch.set_num_threads(1)
PRIORS = Path(__file__).resolve().parents[4] / "mole_cli" / "priors" / "crawler-cripple"
H, EVERY, CLIP = 10, 10, 3.0
YAW_SIN, YAW_COS = OBS_NAMES.index("yaw_sin"), OBS_NAMES.index("yaw_cos")
prior, model, meta = load_model(PRIORS / "prior.safetensors", expect_env="crawler", expect_family="cripple")
plain, plain_model, _ = load_model(PRIORS / "mbrl.safetensors", expect_env="crawler", expect_family="cripple")
trained = training_settings(meta)
k, lr = trained["k"], trained["inner_lr"]


def yaw(obs: torch.Tensor) -> torch.Tensor:
    return torch.atan2(obs[..., YAW_SIN], obs[..., YAW_COS])


def rollout_yaw_change(m, params, s0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    s = s0
    with torch.no_grad():
        for a in actions:
            s = m.predict(params, s, a)
    return torch.remainder(yaw(s) - yaw(s0) + torch.pi, 2 * torch.pi) - torch.pi


for trial in sys.argv[1:]:
    steps = pd.read_parquet(Path(trial) / "steps.parquet", columns=["obs", "action"])
    obs = torch.tensor(np.stack(steps["obs"].to_numpy()), dtype=torch.float32)
    act = torch.tensor(np.stack(steps["action"].to_numpy()), dtype=torch.float32)
    errors = {"plain": [], "prior": [], "prior + 1 step": []}
    for t in range(k, len(obs) - H, EVERY):
        true = torch.remainder(yaw(obs[t + H]) - yaw(obs[t]) + torch.pi, 2 * torch.pi) - torch.pi
        support = Transitions(obs[t - k:t], act[t - k:t], obs[t - k + 1:t + 1])
        adapted = sgd_step(model.loss, prior, support, lr, max_norm=CLIP)
        for name, m, p in (("plain", plain_model, plain), ("prior", model, prior), ("prior + 1 step", model, adapted)):
            errors[name].append(float(rollout_yaw_change(m, p, obs[t], act[t:t + H]) - true))
    schedule = json.loads((Path(trial) / "config.json").read_text())["schedule"]
    for name, e in errors.items():
        e = np.degrees(np.array(e))
        print(f"{Path(trial).name:<38} {schedule:<18} {name:<15} yaw change over {H} steps: "
              f"mean error {e.mean():+6.2f}°  rms {np.sqrt(np.mean(e ** 2)):5.2f}°  (n = {len(e)})")

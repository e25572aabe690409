"""One k-shot step that adapts the actuator gains, offline on held-out windows: the held-out
rollouts of `diagnostics.adaptation held-out` (same tasks, seeds and windows), scored once per gain
step size, for the prior and the plain model; the network step of each for reference.

usage: gain_steps.py ENV FAMILY [GAIN_LR ...]
"""
import json
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.diagnostics.adaptation import _gain_ratios, held_out_rollouts  # noqa: E402
from mole_cli.learning.maml import adapted_loss  # noqa: E402
from mole_cli.online.methods import PLAIN_ONLINE_LR  # noqa: E402
from mole_cli.runtime import resolve_precision  # noqa: E402
from mole_cli.stages.models import shipped_model  # noqa: E402

env, family = sys.argv[1], sys.argv[2]
rates = [float(x) for x in sys.argv[3:]] or [0.3, 1.0, 3.0, 10.0, 30.0]
buf, returns, (prior, model), (plain, plain_model), trained, _ = held_out_rollouts(
    env, family, shipped_model(env, family, "prior"), shipped_model(env, family, "mbrl"), 12, 300, 0,
    resolve_precision("auto"))
k, m, lr = trained["k"], trained["m"], trained["inner_lr"]
windows = buf.sample_windows(512, k, m, torch.Generator().manual_seed(0))
pre, post = adapted_loss(model, prior, windows, k, m, lr)
ppre, ppost = adapted_loss(plain_model, plain, windows, k, m, PLAIN_ONLINE_LR)
rows = [dict(adapt="network", gain_lr=None, prior_pre=pre, prior_post=post, plain_pre=ppre, plain_post=ppost,
             step_ratio=post / pre, plain_step_ratio=ppost / ppre, prior_vs_plain=post / ppost)]
for adapt in ("gains", "both"):
    for rate in rates:
        rows.append(_gain_ratios(model, prior, plain_model, plain, windows, k, m, lr, adapt, rate, returns, {}))
print(f"{env}-{family}: K = {k}, M = {m}, η = {lr}, 512 windows of 12 held-out tasks x 300 steps")
print("| adapt | gain step | prior one step / none | plain one step / none | prior / plain after the step |")
print("|---|---|---|---|---|")
for r in rows:
    print(f"| {r['adapt']} | {r['gain_lr'] if r['gain_lr'] is not None else '–'} | {r['step_ratio']:.3f} | "
          f"{r['plain_step_ratio']:.3f} | {r['prior_vs_plain']:.3f} |")
Path(sys.argv[0]).with_name(f"gain-steps-{env}-{family}.json").write_text(json.dumps(rows, indent=1))

"""Per-window one-step adaptation on a meta-train run's newest validation windows: is the mean
ratio a few windows blowing up, or every window? Also what a clipped step would have given.
Usage: python windows.py RUN_DIR ITERATION"""
import sys
from pathlib import Path

import numpy as np
import torch
from torch.func import grad, vmap

from mole_cli.io.checkpoint import load_model
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.maml import split_tasks
from mole_cli.learning.model import as_loss_fn
from mole_cli.learning.transitions import Transitions
from mole_cli.runtime import derive_seeds

torch.set_num_threads(1)
run, it = Path(sys.argv[1]), int(sys.argv[2])
K, M, ETA = 64, 16, 0.01
first = RolloutBuffer.load(run / "data" / "val-iter00.parquet")
buf = RolloutBuffer(first.obs_dim, first.action_dim)
for i in range(it + 1):
    buf.extend(RolloutBuffer.load(run / "data" / f"val-iter{i:02d}.parquet"))
gen = torch.Generator().manual_seed(derive_seeds(0, 1, stream=2000 + it)[0])
tasks = buf.sample_windows(256, K, M, gen)
support, query = split_tasks(tasks, K, M)
for name in ("prior", "mbrl"):
    params, model, _ = load_model(run / f"{name}.safetensors")
    loss_fn = as_loss_fn(model)

    def one(sup, qry, clip):
        g = grad(loss_fn)(params, Transitions(*sup))
        norm = torch.sqrt(sum((v ** 2).sum() for v in g.values()))
        scale = torch.clamp(clip / norm, max=1.0) if clip > 0 else 1.0
        after = loss_fn({n: params[n] - ETA * scale * g[n] for n in params}, Transitions(*qry))
        return loss_fn(params, Transitions(*qry)), after, norm

    sup = (support.obs, support.action, support.next_obs)
    qry = (query.obs, query.action, query.next_obs)
    for clip in (0.0, 10.0, 3.0, 1.0):
        pre, post, norm = vmap(lambda s, q: one(s, q, clip))(sup, qry)
        r = (post / pre).numpy()
        print(f"{name} clip {clip:>4}: mean pre {pre.mean():.4f} post {post.mean():.4f} (ratio of means {post.mean() / pre.mean():.3f}); "
              f"per-window ratio median {np.median(r):.3f}, share hurt {np.mean(r > 1):.2f}, worst {r.max():.1f}; "
              f"grad norm median {norm.median():.1f} max {norm.max():.1f}")

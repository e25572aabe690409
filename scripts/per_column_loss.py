"""Issue-3 diagnostic: held-out loss per observation column, before and after one adapt step
(the inner lr, K = M = 16) from a meta-train run's prior and plain model: where the error is,
and which columns the adapt step improves.

Usage: python scripts/per_column_loss.py RUN_DIR ENV FAMILY
       (e.g. runs/priors-paper/cheetah-slopes cheetah slopes)

Uses the last finished iteration's checkpoints and the run's held-out rollouts; 96 windows,
seeded. Columns are listed by the prior's unadapted loss, largest first.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from torch import Tensor
from torch.func import grad

import tasks
from mole_cli.learning.maml import INNER_LR, split_tasks
from mole_cli.learning.model import DynamicsModel, Params
from mole_cli.learning.transitions import Transitions

sys.path.insert(0, str(Path(__file__).resolve().parent))
from inner_lr_sweep import load_run  # noqa: E402  (a sibling script, not a package)

K = 16
WINDOWS = 96


def per_column(model: DynamicsModel, params: Params, support: Transitions, query: Transitions) -> tuple[Tensor, Tensor]:
    """Mean squared error per column on the query windows, before and after one adapt step on
    each window's support part. Shapes: support, query (B, K, ...) -> (S,), (S,)."""
    before, after = torch.zeros(model.config.obs_dim), torch.zeros(model.config.obs_dim)
    for b in range(support.obs.shape[0]):
        sup = Transitions(support.obs[b], support.action[b], support.next_obs[b])
        qry = Transitions(query.obs[b], query.action[b], query.next_obs[b])
        g = grad(lambda p: model.loss(p, sup))(params)
        adapted = {n: params[n] - INNER_LR * g[n] for n in params}
        with torch.no_grad():
            before += model.sq_error(params, qry).mean(0)
            after += model.sq_error(adapted, qry).mean(0)
    return before / support.obs.shape[0], after / support.obs.shape[0]


def main(run: Path, env: str, family: str) -> None:
    torch.set_num_threads(1)
    _, model, prior, plain, val = load_run(run)
    support, query = split_tasks(val.sample_windows(WINDOWS, K, K, torch.Generator().manual_seed(7)), K, K)
    names = tasks.ENVS[env].make(family).obs_names
    pb, pa = per_column(model, prior, support, query)
    mb, ma = per_column(model, plain, support, query)
    print("total prior %.4f -> %.4f  plain %.4f -> %.4f" % (pb.mean(), pa.mean(), mb.mean(), ma.mean()))
    print("dim | name | prior before | prior after | plain before | plain after | share of prior loss")
    for d in torch.argsort(pb, descending=True).tolist():
        print(f"{d} | {names[d]} | {pb[d]:.4f} | {pa[d]:.4f} | {mb[d]:.4f} | {ma[d]:.4f} | {pb[d] / pb.sum():.3f}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2], sys.argv[3])

"""Issue-3 diagnostic: held-out loss per observation column, before and after one adapt step
(lr 0.01, K = M = 16) from a meta-train run's prior and plain model: where the error is, and
which columns the adapt step improves.

Usage: python scripts/per_column_loss.py RUN_DIR ENV FAMILY   (e.g. runs/priors-paper/cheetah-slopes cheetah slopes)

Uses the last finished iteration's checkpoints and the run's held-out rollouts; 96 windows, seeded.
"""
import json, sys, torch
from pathlib import Path
from torch.func import grad
from mole_cli.checkpoint import load_model
from mole_cli.data import RolloutBuffer
from mole_cli.maml import split_tasks
from mole_cli.transitions import Transitions
import tasks
torch.set_num_threads(1)
run = Path(sys.argv[1]); it = json.loads((run / "state.json").read_text())["completed_iterations"] - 1
prior, model, _ = load_model(run / "checkpoints" / f"iter{it:02d}-prior.safetensors")
plain, _, _ = load_model(run / "checkpoints" / f"iter{it:02d}-mbrl.safetensors")
val = RolloutBuffer.load(run / "data" / "val-iter00.parquet")
for i in range(1, it + 1): val.extend(RolloutBuffer.load(run / "data" / f"val-iter{i:02d}.parquet"))
windows = val.sample_windows(96, 16, 16, torch.Generator().manual_seed(7))
sup, qry = split_tasks(windows, 16, 16)
names = tasks.ENVS[sys.argv[2]].make(sys.argv[3]).obs_names
def per_dim(params):
    before, after = 0, 0
    for b in range(sup.obs.shape[0]):
        s = Transitions(sup.obs[b], sup.action[b], sup.next_obs[b]); q = Transitions(qry.obs[b], qry.action[b], qry.next_obs[b])
        g = grad(lambda p: model.loss(p, s))(params)
        ad = {n: params[n] - 0.01 * g[n] for n in params}
        with torch.no_grad():
            before = before + model.sq_error(params, q).mean(0); after = after + model.sq_error(ad, q).mean(0)
    return before / sup.obs.shape[0], after / sup.obs.shape[0]
pb, pa = per_dim(prior); mb, ma = per_dim(plain)
order = torch.argsort(pb, descending=True)
print("total prior %.4f -> %.4f  plain %.4f -> %.4f" % (pb.mean(), pa.mean(), mb.mean(), ma.mean()))
print("dim | name | prior before | prior after | plain before | plain after | share of prior loss")
for d in order.tolist():
    print(f"{d} | {names[d]} | {pb[d]:.4f} | {pa[d]:.4f} | {mb[d]:.4f} | {ma[d]:.4f} | {pb[d]/pb.sum():.3f}")

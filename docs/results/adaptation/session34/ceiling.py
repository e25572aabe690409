"""How much lower can any adaptation bring a family's held-out query loss than the plain model's?

The held-out rollouts and windows of `mole_cli.diagnostics.adaptation held-out` (same seeds: 12
unseen training-distribution tasks x 300 steps under k-shot MPC from the prior; 512 windows of
K = 64 + M = 16), and on them, besides its one-step numbers:

  support fit   the plain model (or the prior) fine-tuned on each window's K support transitions
                with Adam for N steps (N and the step size over a grid; every grid point is
                reported, so the best one is an optimistic bound: it is chosen on the query);
  task fit      per rollout, four query blocks of M transitions held out and the model fine-tuned
                with Adam on every other transition of the same task (about 230): what the task's
                own data can teach the network at all, far more than one step from K = 64 gets.

Ratios are to the plain model's query loss after its one online step (the Done-when's
denominator). If the task fit cannot get 10% below it, no prior can reach 0.90 one step from it.

usage: ceiling.py ENV FAMILY OUT.json [TASKS] [STEPS]

Its task fit became `python -m mole_cli.diagnostics.ceiling` (same numbers, plus the other-task
control); this script also keeps the support fit.
"""
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
import tasks
from mole_cli.diagnostics.adaptation import HELD_OUT_STREAM
from mole_cli.diagnostics.ceiling import fine_tune
from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.learning.maml import adapted_loss
from mole_cli.learning.transitions import Transitions
from mole_cli.online.methods import PLAIN_ONLINE_LR
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.runtime import derive_seeds
from mole_cli.stages.rollouts import AgentPolicy, collect

SUPPORT_GRID = [(lr, n) for lr in (1e-4, 3e-4, 1e-3) for n in (5, 20)]
TASK_GRID = [(lr, n) for lr in (1e-4, 3e-4, 1e-3) for n in (50, 200)]
BLOCKS, M = 4, 16
SUPPORT_WINDOWS = 64


def query_loss(model, params, batch: Transitions) -> float:
    with torch.no_grad():
        return float(model.loss(params, batch))


def support_fit(model, params, windows: Transitions, k: int) -> dict:
    """Mean query loss after fitting each window's own support, per grid point (one fit per window)."""
    out = {}
    for lr in sorted({lr for lr, _ in SUPPORT_GRID}):
        steps = sorted(n for g, n in SUPPORT_GRID if g == lr)
        sums = dict.fromkeys(steps, 0.0)
        for w in range(windows.obs.shape[0]):
            sup = Transitions(windows.obs[w, :k], windows.action[w, :k], windows.next_obs[w, :k])
            qry = Transitions(windows.obs[w, k:], windows.action[w, k:], windows.next_obs[w, k:])
            for n, fitted in fine_tune(model, params, sup, lr, steps):
                sums[n] += query_loss(model, fitted, qry)
        for n in steps:
            out[f"lr={lr:g},steps={n}"] = sums[n] / windows.obs.shape[0]
    return out


def task_fit(model, params, buf, gen: torch.Generator) -> dict:
    """Per rollout: BLOCKS query blocks of M held out, fit on the rest; mean query loss per grid point."""
    before, after = [], {f"lr={lr:g},steps={n}": [] for lr, n in TASK_GRID}
    for r in buf.rollouts:
        t = r.transitions()
        length = t.obs.shape[0]
        starts = torch.randperm(length // M, generator=gen)[:BLOCKS] * M
        mask = torch.zeros(length, dtype=torch.bool)
        for s in starts.tolist():
            mask[s:s + M] = True
        qry = Transitions(t.obs[mask], t.action[mask], t.next_obs[mask])
        train = Transitions(t.obs[~mask], t.action[~mask], t.next_obs[~mask])
        before.append(query_loss(model, params, qry))
        for lr in sorted({lr for lr, _ in TASK_GRID}):
            steps = sorted(n for g, n in TASK_GRID if g == lr)
            for n, fitted in fine_tune(model, params, train, lr, steps):
                after[f"lr={lr:g},steps={n}"].append(query_loss(model, fitted, qry))
    return {"none": float(np.mean(before)), **{key: float(np.mean(v)) for key, v in after.items()}}


def main() -> None:
    env_name, family, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    n_tasks = int(sys.argv[4]) if len(sys.argv) > 4 else 12
    n_steps = int(sys.argv[5]) if len(sys.argv) > 5 else 300
    torch.set_num_threads(1)
    seed, n_windows = 0, 512
    t0 = time.time()
    fam = ROOT / "mole_cli/priors" / f"{env_name}-{family}"
    env = tasks.ENVS[env_name].make(family)
    prior, model, meta = load_model(fam / "prior.safetensors", expect_env=env_name, expect_family=family)
    plain, plain_model, _ = load_model(fam / "mbrl.safetensors", expect_env=env_name, expect_family=family)
    trained = training_settings(meta)
    k, m, lr = trained["k"], trained["m"], trained["inner_lr"]
    policy_seeds = iter(derive_seeds(seed, 10_000, stream=HELD_OUT_STREAM + 1))

    def make_policy():
        agent = make_agent(model, prior, "kshot", env.action_space.low, env.action_space.high,
                           seed=next(policy_seeds), k=k, lr=lr,
                           planner=planner_config(trained["planner"], precision="fp32"),
                           family=env.action_family())
        return AgentPolicy(agent, trained["score"] or "shaped"), agent.observe

    buf, _ = collect(env, n_tasks, n_steps, seed, stream=HELD_OUT_STREAM, make_policy=make_policy,
                     label=f"{env_name}-{family}: held-out rollouts")
    print(f"rollouts {time.time() - t0:.0f} s", flush=True)
    windows = buf.sample_windows(n_windows, k, m, torch.Generator().manual_seed(seed))
    prior_pre, prior_post = adapted_loss(model, prior, windows, k, m, lr)
    plain_pre, plain_post = adapted_loss(plain_model, plain, windows, k, m, PLAIN_ONLINE_LR)
    res = {"env": env_name, "family": family, "tasks": n_tasks, "steps": n_steps, "windows": n_windows, "k": k, "m": m,
               "inner_lr": lr, "prior_pre": prior_pre, "prior_post": prior_post, "plain_pre": plain_pre, "plain_post": plain_post}
    print(json.dumps(res), flush=True)
    # Support fits on a fixed subset of the windows (one fit per window is the cost).
    sub = Transitions(windows.obs[:SUPPORT_WINDOWS], windows.action[:SUPPORT_WINDOWS], windows.next_obs[:SUPPORT_WINDOWS])
    _, sub_plain_post = adapted_loss(plain_model, plain, sub, k, m, PLAIN_ONLINE_LR)
    res["support_windows"] = SUPPORT_WINDOWS
    res["support_plain_post"] = sub_plain_post
    for name, (mdl, p) in {"plain": (plain_model, plain), "prior": (model, prior)}.items():
        res[f"support_fit_{name}"] = support_fit(mdl, p, sub, k)
        print(name, "support fit", {key: round(v / sub_plain_post, 3) for key, v in res[f"support_fit_{name}"].items()},
              f"{time.time() - t0:.0f} s", flush=True)
    for name, (mdl, p) in {"plain": (plain_model, plain), "prior": (model, prior)}.items():
        res[f"task_fit_{name}"] = task_fit(mdl, p, buf, torch.Generator().manual_seed(seed + 1))
        print(name, "task fit", res[f"task_fit_{name}"], f"{time.time() - t0:.0f} s", flush=True)
    res["wall_s"] = time.time() - t0
    out.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()

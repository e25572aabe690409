"""Does one gradient step from the prior adapt? Offline on held-out windows, and in closed loop.

``held-out``     fresh training-distribution tasks (seeds no meta-training run uses), rolled out by
                 k-shot MPC from the prior (the data a trial sees); on windows of K support + M
                 query transitions: the prior's query loss before and after one step of its own η,
                 and the plain model's after one step of the online step it uses (0.01), so
                 ``post/pre`` and ``prior post / plain post`` are the two adaptation ratios.
``closed-loop``  returns of k-shot adaptation against the unadapted prior (k-shot at step 0) on
                 held-out training-distribution tasks, the same seeds for both.

    python -m mole_cli.diagnostics.adaptation held-out --env cheetah --family malfunction --prior P --plain M
    python -m mole_cli.diagnostics.adaptation closed-loop --env crawler --family cripple --prior P --workers 2
"""

from __future__ import annotations

import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch
import typer

from mole_cli.diagnostics import PRECISION_OPT, run_cli
from mole_cli.errors import MoleError
from mole_cli.learning.action_gain import ADAPT, GAIN_LR, PAPER_ADAPT, check_adapt
from mole_cli.learning.functional import Params
from mole_cli.learning.model import DynamicsModel
from mole_cli.runtime import configure_cpu, resolve_precision

if TYPE_CHECKING:
    from mole_cli.io.rollouts import RolloutBuffer

#: Seed stream of held-out tasks: meta-training draws its rollouts from streams below 10_000.
HELD_OUT_STREAM = 50_000
#: Streams of the held-out rollouts' policy seeds, and of the resets of their second rollouts.
POLICY_STREAM, AGAIN_STREAM = HELD_OUT_STREAM + 1, HELD_OUT_STREAM + 2


class HeldOut(NamedTuple):
    """Held-out rollouts and the models that made and judge them."""

    buf: "RolloutBuffer"
    returns: list[float]
    prior: tuple[Params, DynamicsModel]
    plain: tuple[Params, DynamicsModel]
    trained: dict
    #: A second rollout of each task (same task, another start and policy seed), if asked for.
    again: "RolloutBuffer | None" = None


def held_out_rollouts(env_name: str, family: str, prior_path: Path, plain_path: Path, n_tasks: int = 12,
                      steps: int = 300, seed: int = 0, precision: str = "bf16", again: bool = False) -> HeldOut:
    """Rollouts of k-shot MPC from the prior on ``n_tasks`` fresh training-distribution tasks (the data
    a trial sees); with ``again`` also a second rollout of each of the same tasks."""
    import tasks
    from mole_cli.io.checkpoint import load_model, training_settings
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.planner import planner_config
    from mole_cli.runtime import derive_seeds
    from mole_cli.stages.rollouts import AgentPolicy, collect

    prior, model, meta = load_model(prior_path, expect_env=env_name, expect_family=family)
    plain, plain_model, _ = load_model(plain_path, expect_env=env_name, expect_family=family)
    trained = training_settings(meta)
    env = tasks.ENVS[env_name].make(family, train_set=trained["train_set"],  # the prior's own task distribution
                                    heights=trained["heights"])
    policy_seeds = iter(derive_seeds(seed, 10_000, stream=POLICY_STREAM))

    def make_policy():
        agent = make_agent(model, prior, "kshot", env.action_space.low, env.action_space.high,
                           seed=next(policy_seeds), k=trained["k"], lr=trained["inner_lr"],
                           planner=planner_config(trained["planner"], precision=precision),
                           family=env.action_family())
        return AgentPolicy(agent, trained["score"] or "shaped"), agent.observe

    buf, returns = collect(env, n_tasks, steps, seed, stream=HELD_OUT_STREAM, make_policy=make_policy,
                           label=f"{env_name}-{family}: held-out rollouts")
    second = None
    if again:
        second, _ = collect(env, n_tasks, steps, seed, stream=AGAIN_STREAM, make_policy=make_policy,
                            label=f"{env_name}-{family}: the same tasks again", task_stream=HELD_OUT_STREAM)
    return HeldOut(buf, returns, (prior, model), (plain, plain_model), trained, second)


def held_out_ratios(env_name: str, family: str, prior_path: Path, plain_path: Path, n_tasks: int = 12,
                    steps: int = 300, n_windows: int = 512, seed: int = 0, precision: str = "bf16",
                    max_grad_norm: float | None = None, adapt: str = PAPER_ADAPT, gain_lr: float = GAIN_LR) -> dict:
    """Adaptation ratios of a prior (and its plain model) on held-out on-policy windows; with
    ``max_grad_norm`` also those of the clipped step (the online methods' ``--max-grad-norm``);
    ``adapt`` gains or both: the steps adapt the actuator gains (step ``gain_lr``) too, for both
    models (the rollouts stay k-shot's on the network)."""
    from mole_cli.learning.maml import adapted_loss
    from mole_cli.online.methods import PLAIN_ONLINE_LR

    buf, returns, (prior, model), (plain, plain_model), trained, _ = held_out_rollouts(
        env_name, family, prior_path, plain_path, n_tasks, steps, seed, precision)
    k, m, lr = trained["k"], trained["m"], trained["inner_lr"]
    windows = buf.sample_windows(n_windows, k, m, torch.Generator().manual_seed(seed))
    if adapt != PAPER_ADAPT:
        return _gain_ratios(model, prior, plain_model, plain, windows, k, m, lr, adapt, gain_lr, returns,
                            dict(env=env_name, family=family, tasks=n_tasks, windows=n_windows, k=k, m=m))
    prior_pre, prior_post = adapted_loss(model, prior, windows, k, m, lr)
    plain_pre, plain_post = adapted_loss(plain_model, plain, windows, k, m, PLAIN_ONLINE_LR)
    _, plain_post_eta = adapted_loss(plain_model, plain, windows, k, m, lr)
    clipped = {}
    if max_grad_norm is not None:
        _, prior_clip = adapted_loss(model, prior, windows, k, m, lr, max_norm=max_grad_norm)
        _, plain_clip = adapted_loss(plain_model, plain, windows, k, m, PLAIN_ONLINE_LR, max_norm=max_grad_norm)
        clipped = dict(max_grad_norm=max_grad_norm, prior_post_clipped=prior_clip, step_ratio_clipped=prior_clip / prior_pre,
                       plain_post_clipped=plain_clip, prior_vs_plain_clipped=prior_clip / plain_clip)
    return dict(env=env_name, family=family, tasks=n_tasks, windows=n_windows, k=k, m=m,
                inner_lr=lr if isinstance(lr, float) else "learned",
                prior_pre=prior_pre, prior_post=prior_post, step_ratio=prior_post / prior_pre,
                plain_pre=plain_pre, plain_post=plain_post, plain_post_at_eta=plain_post_eta,
                prior_vs_plain=prior_post / plain_post,
                prior_vs_best_plain=prior_post / min(plain_post, plain_post_eta, plain_pre),
                mean_rollout_return=float(np.mean(returns)), **clipped)


def _gain_ratios(model, prior, plain_model, plain, windows, k, m, lr, adapt, gain_lr, returns, head) -> dict:
    """``held_out_ratios`` with steps that adapt the actuator gains (``adapt`` gains or both)."""
    from mole_cli.learning.action_gain import adaptation
    from mole_cli.learning.maml import adapted_loss
    from mole_cli.online.methods import PLAIN_ONLINE_LR

    out = dict(head, adapt=adapt, gain_lr=gain_lr)
    for name, mdl, params, step in (("prior", model, prior, lr), ("plain", plain_model, plain, PLAIN_ONLINE_LR)):
        a = adaptation(mdl, params, adapt, step, gain_lr)
        out[f"{name}_pre"], out[f"{name}_post"] = adapted_loss(a.loss_fn, a.init, windows, k, m, a.step)
    return dict(out, step_ratio=out["prior_post"] / out["prior_pre"], prior_vs_plain=out["prior_post"] / out["plain_post"],
                plain_step_ratio=out["plain_post"] / out["plain_pre"], mean_rollout_return=float(np.mean(returns)))


def closed_loop_trial(env_name: str, family: str, prior_path: Path, task: int, seed: int, variant: str,
                      steps: int = 2000, precision: str = "bf16", online_steps: int = 1,
                      k: int | None = None, horizon: int | None = None, adapt: str = PAPER_ADAPT,
                      gain_lr: float = GAIN_LR) -> dict:
    """One trial on held-out task ``task``: k-shot (``variant="kshot"``, ``online_steps`` steps from
    the prior per time step, on the newest ``k`` transitions: None, the prior's K; ``adapt`` says
    what its steps change, the actuator gains at ``gain_lr``) or the unadapted prior (the same
    warm-up of K steps); ``horizon`` None plans over the preset's."""
    import tasks
    from mole_cli.config import trial_config
    from mole_cli.io.checkpoint import load_model, training_settings
    from mole_cli.stages.trial import resolve_trial, trial_steps

    spec = tasks.ENVS[env_name]
    fam = spec.family(family)
    params, model, meta = load_model(prior_path, expect_env=env_name, expect_family=family)
    sample = fam.train_sampler(training_settings(meta)["train_set"])  # the prior's own task distribution
    schedule = sample(np.random.default_rng([HELD_OUT_STREAM, task]))
    lr = {"kshot": None, "unadapted": 0.0}[variant]
    cfg = resolve_trial(trial_config(env=env_name, family=family, schedule=f"held-out-{task}",
                                     method="kshot", seed=seed, preset="default", steps=steps,
                                     precision=precision, prior=str(prior_path), lr=lr, k=k, horizon=horizon,
                                     online_steps=online_steps if variant == "kshot" else 1,
                                     adapt=adapt if variant == "kshot" else PAPER_ADAPT, gain_lr=gain_lr))
    env = spec.make(family, schedule, max_steps=steps + cfg.k, heights=cfg.heights)
    total, x0, x = 0.0, None, None
    for rec in trial_steps(cfg, env, model, params):
        total += rec.reward
        x0 = rec.x if x0 is None else x0
        x = rec.x
    params_text = (json.dumps({key: np.round(np.asarray(v), 3).tolist()
                               for key, v in schedule.segments[0].task.perturbation.items()})
                   if fam.axis == "time" else schedule.name)
    return dict(task=task, params=params_text, seed=seed, variant=variant, k=cfg.k, adapt=cfg.adapt, ret=total,
                distance=x - x0)


def _one_thread() -> None:
    # A worker beside others: one torch thread each. Two threads per process on a shared core
    # spin-wait for each other and slow every trial several-fold (docs/results/speed.md).
    configure_cpu(1)


def closed_loop(env_name: str, family: str, prior_path: Path, n_tasks: int = 3, seeds: int = 3,
                steps: int = 2000, precision: str = "bf16", workers: int = 1, online_steps: int = 1,
                variants: tuple[str, ...] = ("kshot", "unadapted"), k: int | None = None,
                adapt: str = PAPER_ADAPT, gain_lr: float = GAIN_LR) -> list[dict]:
    """Return of k-shot and of the unadapted prior on each held-out task and seed.

    Each trial depends on its task, seed and variant alone, so ``workers`` > 1 (one process and one
    torch thread each) gives the same numbers as one process, in a fraction of the time."""
    jobs = [(env_name, family, prior_path, i, seed, variant, steps, precision, online_steps, k, None, adapt, gain_lr)
            for i in range(n_tasks) for seed in range(seeds) for variant in variants]
    if workers <= 1:
        return [closed_loop_trial(*job) for job in jobs]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context,
                             initializer=_one_thread) as pool:
        return list(pool.map(closed_loop_trial, *zip(*jobs)))


app = typer.Typer(add_completion=False, help=__doc__.split("\n\n")[0])


def _check_adapt(adapt: str, gain_lr: float) -> None:
    from mole_cli.options import check_lr

    check_adapt(adapt)
    check_lr("gain-lr", gain_lr)


@app.command("held-out")
def held_out_cmd(env: str = typer.Option(...), family: str = typer.Option(...),
                 prior: Path = typer.Option(...), plain: Path = typer.Option(...), tasks: int = 12,
                 steps: int = 300, windows: int = 512, seed: int = 0, precision: str = PRECISION_OPT,
                 max_grad_norm: float = typer.Option(0.0, help="also the step clipped to this gradient norm (0: not)"),
                 adapt: str = typer.Option(PAPER_ADAPT, help=f"what the steps adapt: {', '.join(ADAPT)}"),
                 gain_lr: float = typer.Option(GAIN_LR, help="step size of the actuator gains (--adapt gains, both)"),
                 json_out: Path | None = typer.Option(None, "--json")) -> None:
    """Adaptation ratios on held-out windows."""
    _check_adapt(adapt, gain_lr)
    if adapt != PAPER_ADAPT and max_grad_norm:
        raise MoleError("--max-grad-norm applies to the network's step only; drop it with --adapt gains or both")
    row = held_out_ratios(env, family, prior, plain, tasks, steps, windows, seed, resolve_precision(precision),
                          max_grad_norm or None, adapt, gain_lr)
    for key, value in row.items():
        print(f"{key}: {value:.4f}" if isinstance(value, float) else f"{key}: {value}")
    if json_out is not None:
        json_out.write_text(json.dumps(row, indent=1))


@app.command("closed-loop")
def closed_loop_cmd(env: str = typer.Option(...), family: str = typer.Option(...), prior: Path = typer.Option(...),
                    tasks: int = 3, seeds: int = 3, steps: int = 2000, precision: str = PRECISION_OPT,
                    workers: int = typer.Option(1, help="trials in parallel, one process and one torch thread each"),
                    online_steps: int = typer.Option(1, help="k-shot's SGD steps per time step, each time from the prior"),
                    kshot_only: bool = typer.Option(False, help="only the k-shot trials (the unadapted ones do not "
                                                    "depend on --online-steps)"),
                    k: int = typer.Option(0, help="k-shot's window K, and the warm-up of both variants (0: the prior's K)"),
                    adapt: str = typer.Option(PAPER_ADAPT, help=f"what k-shot's steps adapt: {', '.join(ADAPT)}"),
                    gain_lr: float = typer.Option(GAIN_LR, help="step size of the actuator gains (--adapt gains, both)"),
                    json_out: Path | None = typer.Option(None, "--json")) -> None:
    """k-shot against the unadapted prior on held-out training-distribution tasks."""
    if workers < 1:
        raise MoleError(f"--workers must be at least 1, got {workers}")
    if online_steps < 1:
        raise MoleError(f"--online-steps must be at least 1, got {online_steps}")
    if k < 0:
        raise MoleError(f"--k must be positive (or 0 for the prior's K), got {k}")
    _check_adapt(adapt, gain_lr)
    variants = ("kshot",) if kshot_only else ("kshot", "unadapted")
    rows = closed_loop(env, family, prior, tasks, seeds, steps, resolve_precision(precision), workers,
                       online_steps, variants, k or None, adapt, gain_lr)
    for r in rows:
        print(f"task {r['task']} seed {r['seed']} {r['variant']:>9}: return {r['ret']:8.1f}  distance {r['distance']:6.2f} m")
    for variant in variants:
        rets = [r["ret"] for r in rows if r["variant"] == variant]
        print(f"{variant}: mean return {np.mean(rets):.1f} ± {np.std(rets):.1f} over {len(rets)} trials")
    if json_out is not None:
        json_out.write_text(json.dumps(rows, indent=1))


def main() -> None:
    run_cli(lambda: app(standalone_mode=True))


if __name__ == "__main__":
    main()

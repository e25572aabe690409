"""`mole trial`: one online-adaptation trial (paper Sec. 7, Algorithm 1 inside MPC).

A warm-up of K random-action steps in the schedule's first task fills the window; then, for
each of the trial's steps: the method's latest update (made from the newest K transitions)
picks the planning parameters, the planner chooses an action, the simulator steps, and the new
transition updates the method. Each step becomes one ``StepRecord`` for the ``RunWriter``; the
loop itself does no I/O.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from mole_cli.config import TrialConfig, trial_config
from mole_cli.errors import MoleError
from mole_cli.io.artefacts import (
    CONFIG_NAME,
    SUMMARY_NAME,
    RunMeta,
    RunWriter,
    StepRecord,
)
from mole_cli.io.checkpoint import (
    check_control_rate,
    file_digest,
    load_model,
    training_settings,
)
from mole_cli.io.outdir import check_run_folder, claim_output
from mole_cli.online.methods import PLAIN_ONLINE_LR, model_kind
from mole_cli.planning.agent import make_agent
from mole_cli.planning.gait import check_planner_family
from mole_cli.progress import progress
from mole_cli.report.analysis import detected_switches, task_switches
from mole_cli.runtime import (
    atomic_write_json,
    check_writable_dir,
    configure_cpu,
    derive_seeds,
    library_versions,
    read_config_file,
)
from mole_cli.stages.models import shipped_model
from tasks.base import PAPER_HEIGHTS, check_heights


@dataclass
class TrialResult:
    out: Path
    summary: dict


def prepare_out_dir(out: Path, force: bool) -> None:
    """Refuse a finished run unless ``force``; a half-written run directory is redone."""
    check_run_folder(out, "trial")
    if (out / SUMMARY_NAME).exists() and not force:
        raise MoleError(f"{out} already holds a finished run; pass --force to overwrite it or choose another --out")
    check_writable_dir(out)  # RunWriter removes a half-written run's files on entry


def resolve_trial(cfg: TrialConfig) -> TrialConfig:
    """The config with K, η and the control step filled in from the model file and the task
    (a config already resolved comes back unchanged)."""
    import tasks

    if cfg.control_dt is not None:
        return cfg
    path = Path(cfg.prior if model_kind(cfg.method) == "prior" else cfg.plain)
    _, _, meta = load_model(path, expect_env=cfg.env, expect_family=cfg.family)
    wanted = "prior" if model_kind(cfg.method) == "prior" else "mbrl"
    if meta.get("kind") not in (wanted, None):
        raise MoleError(f"model file {path} is a {meta.get('kind')!r} model; method {cfg.method} needs a "
                        f"{'MAML prior (--prior)' if wanted == 'prior' else 'plain model (--plain)'}")
    trained = training_settings(meta)
    if meta.get("kind") != "prior":
        # A plain model was never trained for a step size: its online step is the paper's.
        trained["inner_lr"] = PLAIN_ONLINE_LR
    return resolve_model_settings(cfg, trained, float(tasks.ENVS[cfg.env].env_class.CONTROL_DT), path)


def resolve_model_settings(cfg: TrialConfig, trained: dict, control_dt: float, path: Path) -> TrialConfig:
    """Fill K and η from what the model was trained with (unless given: then the config records
    that they were overrides), record the control step, and refuse a model trained at another rate."""
    check_control_rate(trained, control_dt, path)
    from_model = tuple(key for key in ("k", "lr", "heights") if getattr(cfg, key) is None)
    return dataclasses.replace(cfg, k=cfg.k if cfg.k is not None else trained["k"],
                               lr=cfg.lr if cfg.lr is not None else trained["inner_lr"],
                               heights=check_heights(cfg.heights if cfg.heights is not None else trained["heights"]),
                               control_dt=control_dt, settings_from_model=from_model)


def trial_steps(cfg: TrialConfig, env, model, params) -> Iterator[StepRecord]:
    """The trial loop: yields one record per control step after the warm-up (``cfg`` resolved by
    :func:`resolve_trial`: K and the step size known)."""
    if cfg.k is None or cfg.lr is None:
        raise MoleError("the trial config has no K or step size yet; pass it through resolve_trial first")
    seeds = derive_seeds(cfg.seed, 3, stream=7)
    agent = make_agent(model, params, cfg.method, env.action_space.low, env.action_space.high, seed=seeds[0],
                       k=cfg.k, lr=cfg.lr, planner=cfg.planner_settings(), mixture=cfg.mixture, online_steps=cfg.online_steps,
                       adapt=cfg.adapt, gain_lr=cfg.gain_lr, device=cfg.device, family=env.action_family(),
                       max_grad_norm=cfg.max_grad_norm, online_optimizer=cfg.online_optimizer,
                       online_anchor=cfg.online_anchor)
    warm_rng = np.random.default_rng(seeds[1])
    obs, info = env.reset(seed=seeds[2], options={"warmup_steps": cfg.k})
    for _ in range(cfg.k):  # warm-up: random actions fill the first window
        action = warm_rng.uniform(env.action_space.low, env.action_space.high)
        next_obs, _, _, _, info = env.step(action)
        agent.observe(obs, action, next_obs)
        obs = next_obs
    for t in range(cfg.steps):
        t0 = time.perf_counter()
        step = agent.act(obs, env.score_fn(cfg.score))  # plans on the score; env.step reports the reward
        next_obs, reward, _, _, info = env.step(step.action)
        agent.observe(obs, step.action, next_obs)
        m = step.method
        yield StepRecord(
            t=t, task=info["task"], segment=info["segment"], obs=obs, action=step.action, reward=reward,
            x=info["x"], probs=m.probs.tolist() if m else [1.0], active=m.active if m else 0,
            n_components=m.n_components if m else 1, created=m.created if m else False,
            predicted_return=step.predicted_return, plan_ms=step.plan_ms, pred_mse=step.pred_mse,
            step_ms=(time.perf_counter() - t0) * 1e3, events=step.events,
        )
        obs = next_obs


def run_trial(cfg: TrialConfig, out: Path, force: bool = False, show_progress: bool = True) -> TrialResult:
    """Run one trial and write run.mcap, steps.parquet and summary.json into ``out``."""
    import tasks

    configure_cpu()
    spec = tasks.ENVS[cfg.env]
    check_planner_family(cfg.planner, spec.make(cfg.family).action_family())  # before any model is looked for
    cfg = resolve_trial(cfg)
    schedule = spec.schedule(cfg.schedule, cfg.family, steps=cfg.steps)
    env = spec.make(cfg.family, schedule, max_steps=cfg.steps + cfg.k, control_dt=cfg.control_dt, heights=cfg.heights)
    kind = model_kind(cfg.method)
    path = Path(cfg.prior if kind == "prior" else cfg.plain)
    params, model, _ = load_model(path, expect_env=cfg.env, expect_family=cfg.family,
                                  expect_obs_dim=env.observation_space.shape[0],
                                  expect_action_dim=env.action_space.shape[0])
    prepare_out_dir(out, force)
    replace = (out / SUMMARY_NAME).exists()  # --force over a finished run: it stays until the new one is whole
    meta = RunMeta(env=cfg.env, family=cfg.family, schedule=cfg.schedule, method=cfg.method, seed=cfg.seed,
                   steps=cfg.steps, n_segments=len(schedule.segments), config=cfg.to_json(),
                   prior_digest=file_digest(path), obs_names=tuple(env.obs_names), action_names=env.action_names)
    with claim_output(out, replace) as claim:
        atomic_write_json(claim.path / CONFIG_NAME, json.loads(cfg.to_json()))
        with RunWriter(claim.path, meta, start_ns=0, dt=float(env.dt)) as writer, progress() as bar:
            task = bar.add_task(f"trial {cfg.env} {cfg.schedule} {cfg.method}", total=cfg.steps,
                                visible=show_progress)
            true_tasks, active = [], []
            for record in trial_steps(cfg, env, model, params):
                writer.write(record)
                true_tasks.append(record.task)
                active.append(record.active)
                bar.advance(task)
            summary = writer.finish({"model_file": str(path), "config": cfg.to_json(),
                                     "task_switches": [list(s) for s in task_switches(true_tasks)],
                                     "detected_switches": [list(s) for s in detected_switches(active)],
                                     "versions": library_versions()})
        claim.commit()
    return TrialResult(out, summary)


def default_trial_dir(env: str, schedule: str, method: str, seed: int) -> Path:
    import tasks

    safe = schedule if schedule in tasks.ENVS[env].schedules else "custom"
    return Path("runs/trial") / f"{env}-{safe}-{method}-s{seed}"


def load_trial_config(path: Path) -> TrialConfig:
    """The config a finished or started run recorded: its ``config.json``, its ``summary.json``, or
    the run directory holding them."""
    path = Path(path)
    if path.is_dir():
        path = path / CONFIG_NAME if (path / CONFIG_NAME).exists() else path / SUMMARY_NAME
    data = read_config_file(path)
    if isinstance(data, dict) and isinstance(data.get("config"), str):  # a summary.json
        data = json.loads(data["config"])
    names = {f.name for f in dataclasses.fields(TrialConfig)}
    if not isinstance(data, dict) or not {"env", "schedule", "method", "seed"} <= data.keys():
        raise MoleError(f"{path} is not a trial config (a run's config.json or summary.json)")
    unknown = sorted(data.keys() - names)
    if unknown:
        raise MoleError(f"{path}: unknown trial settings {', '.join(unknown)}; valid: {', '.join(sorted(names))}")
    data["settings_from_model"] = tuple(data.get("settings_from_model", ()))
    if data.get("control_dt") is not None:  # resolved before heights were recorded: the world's
        data.setdefault("heights", PAPER_HEIGHTS)
    for key in ("prior", "plain"):
        if data.get(key) and not Path(data[key]).exists():
            raise MoleError(f"{path}: model file {data[key]} does not exist")
    return TrialConfig(**data)


def rerun_trial_command(config: Path, out: Path | None, force: bool, as_json: bool = False) -> TrialResult:
    """`mole trial --config FILE`: the recorded run again, setting for setting."""
    import tasks

    cfg = load_trial_config(config)
    sched = tasks.ENVS[cfg.env].schedule(cfg.schedule, cfg.family)
    out = out or default_trial_dir(cfg.env, cfg.schedule, cfg.method, cfg.seed)
    result = run_trial(cfg, out, force)
    _report(result, sched, as_json)
    return result


def _report(result: TrialResult, sched, as_json: bool) -> None:
    if as_json:
        import typer

        typer.echo(json.dumps({"out": str(result.out), **result.summary}))
    else:
        _print_summary(result, sched)


def run_trial_command(*, env: str, family: str, schedule: str, method: str, seed: int, preset: str,
                      prior: Path | None, plain: Path | None, steps: int | None, precision: str, out: Path,
                      device: str, force: bool, mixture: dict | None = None,
                      overrides: dict | None = None, as_json: bool = False) -> TrialResult:
    """`mole trial`: resolve defaults, run, print the output path and a short table."""
    import tasks

    sched = tasks.ENVS[env].schedule(schedule, family)
    kind = model_kind(method)
    prior_path = prior or (shipped_model(env, family, "prior") if kind == "prior" else None)
    plain_path = plain or (shipped_model(env, family, "mbrl") if kind == "plain" else None)
    for p in (prior_path, plain_path):
        if p is not None and not Path(p).exists():
            raise MoleError(f"model file {p} does not exist")
    cfg = trial_config(env=env, family=family, schedule=schedule, method=method, seed=seed, preset=preset,
                       steps=steps or sched.steps, precision=precision, device=device,
                       prior=str(prior_path or ""), plain=str(plain_path or ""), mixture=mixture or {},
                       **(overrides or {}))
    result = run_trial(resolve_trial(cfg), out, force)
    _report(result, sched, as_json)
    return result


SUMMARY_ROWS = 12  # a longer schedule's table shows its first and last segments only


def _switch_line(items: list[str], most: int = 8) -> str:
    if not items:
        return "none"
    return ", ".join(items[:most]) + (f" ... {len(items) - most} more" if len(items) > most else "")


def _print_summary(result: TrialResult, sched) -> None:
    """The output path (plain, so a pipe gets it whole), then a table of the segments the trial
    reached (a segment that never ran is not listed) and a one-line footer."""
    import typer
    from rich.console import Console
    from rich.table import Table

    s = result.summary
    typer.echo(str(result.out))
    rows = []
    start = 0.0
    for i, (seg, ret) in enumerate(zip(sched.segments, s["segment_returns"])):
        if sched.axis == "time" and start >= s["steps"]:
            break
        rows.append((str(i), seg.task.name, f"{ret:.1f}"))
        start += seg.length
    not_reached = len(sched.segments) - len(rows)
    if len(rows) > SUMMARY_ROWS:
        half = SUMMARY_ROWS // 2
        rows = rows[:half] + [("...", f"{len(rows) - 2 * half} more segments", "")] + rows[-half:]
    table = Table(title=f"{s['env']} / {s['schedule']} / {s['method']} / seed {s['seed']}")
    table.add_column("segment")
    table.add_column("task")
    table.add_column("return", justify="right")
    for row in rows:
        table.add_row(*row)
    table.add_row("all", "", f"{s['return']:.1f}")
    console = Console(stderr=False, highlight=False)
    console.print(table)
    if not_reached:
        typer.echo(f"{not_reached} later segment(s) of the schedule not reached in {s['steps']} steps")
    if "task_switches" in s:
        typer.echo(f"task switches: {_switch_line([f'{t} ({k})' for t, k in s['task_switches']])}")
        typer.echo("detected switches: " + _switch_line(
            [f"{t} ({'new' if new else 'reused'} component {c})" for t, c, new in s["detected_switches"]]))
    typer.echo(f"components: {s['n_components']}   wall time: {s['wall_s']:.1f} s "
               f"({1e3 * s['wall_s'] / max(1, s['steps']):.1f} ms/step)")

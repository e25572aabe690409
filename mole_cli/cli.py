"""The `mole` command line: thin Typer commands that build a config and call one stage function.

Every user-facing problem is a ``MoleError``; ``main`` turns it (and Click's usage errors) into one
line on stderr and exit code 2. Paths and tables go to stdout, progress to stderr.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Literal, Optional

import typer

from mole_cli import __version__
from mole_cli.bench_cli import bench
from mole_cli.errors import MoleError
from mole_cli.options import (
    AdaptOpt,
    CandidatesOpt,
    DeviceOpt,
    EnvOpt,
    FamilyOpt,
    ForceOpt,
    GainLrOpt,
    HeightsOpt,
    HorizonOpt,
    MaxGradNormOpt,
    OnlineAnchorOpt,
    OnlineOptimizerOpt,
    OnlineStepsOpt,
    PlannerOpt,
    PrecisionOpt,
    PresetOpt,
    ScoreOpt,
    SeedOpt,
    ThreadsOpt,
    TrainSetOpt,
    check_env,
    check_k,
    check_lr,
    check_online,
    check_only_given,
    check_planning,
    check_positive,
    check_seed,
    check_steps,
    split_methods,
    usage_line,
    use_threads,
)
from mole_cli.planning.planner import PRECISIONS
from mole_cli.plot_cli import plot_app
from mole_cli.runtime import resolve_precision
from mole_cli.stream_cli import stream_app

app = typer.Typer(name="mole", no_args_is_help=True, pretty_exceptions_enable=False, add_completion=False,
                  help="MOLe: continual online adaptation for model-based RL via meta-learning (Nagabandi, Finn, Levine).")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"mole {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the version and exit.")] = False) -> None:
    """MOLe: continual online adaptation for model-based RL via meta-learning (Nagabandi, Finn, Levine)."""


app.add_typer(plot_app, name="plot")  # the `mole plot` commands: mole_cli/plot_cli.py
app.add_typer(stream_app, name="stream")  # `mole stream`: mole_cli/stream_cli.py
app.command()(bench)  # `mole bench`: mole_cli/bench_cli.py


#: Transitions one `mole collect` holds in memory before writing them (a few GB of rows).
MAX_COLLECT = 10_000_000


@app.command()
def collect(
    env: EnvOpt,
    family: FamilyOpt,
    rollouts: Annotated[int, typer.Option(help="Number of rollouts, each under a freshly sampled training task.")] = 16,
    steps: Annotated[int, typer.Option(help="Control steps per rollout.")] = 150,
    policy: Annotated[Literal["random", "mpc"], typer.Option(help="random (uniform actions) or mpc (MPC with --model, k-shot adapted if it is a prior, with its K and η).")] = "random",
    model: Annotated[Optional[Path], typer.Option(help="Model file (.safetensors) for --policy mpc; its training distribution, heights, planner and score are the defaults.")] = None,
    train_set: TrainSetOpt = None,
    heights: HeightsOpt = None,
    planner: PlannerOpt = None,
    candidates: CandidatesOpt = None,
    horizon: HorizonOpt = None,
    seed: SeedOpt = 0,
    out: Annotated[Optional[Path], typer.Option(help="Output Parquet file \\[default: runs/collect/ENV-FAMILY-POLICY-sSEED.parquet].")] = None,
    device: DeviceOpt = "cpu",
    threads: ThreadsOpt = None,
    force: ForceOpt = False,
) -> None:
    """Roll out tasks sampled from a family's training distribution and write them to Parquet (one row per transition, with the task parameters)."""
    check_env(env, family)
    use_threads(threads)
    check_positive("rollouts", rollouts)
    check_steps(steps)
    if rollouts * steps > MAX_COLLECT:  # the buffer is held in memory until written
        raise MoleError(f"--rollouts {rollouts:,} x --steps {steps:,} is {rollouts * steps:,} transitions; one "
                        f"collection holds at most {MAX_COLLECT:,} (write several files)")
    check_seed(seed)
    if policy == "mpc" and model is None:
        raise MoleError("--policy mpc needs --model FILE (a .safetensors written by mole meta-train)")
    check_planning(candidates, horizon, device)
    unused = [name for name, value in (("--model", model), ("--planner", planner), ("--candidates", candidates),
                                       ("--horizon", horizon)) if value is not None]
    if policy == "random" and unused:
        verb = "applies" if len(unused) == 1 else "apply"
        raise MoleError(f"{', '.join(unused)} only {verb} to --policy mpc; random actions plan nothing")
    from mole_cli.stages.collect import collect_to_parquet

    out = out or Path("runs/collect") / f"{env}-{family}-{policy}-s{seed}.parquet"
    path = collect_to_parquet(env=env, family=family, rollouts=rollouts, steps=steps, policy=policy,
                              model_path=model, seed=seed, out=out, force=force, device=device,
                              planner=planner, n_candidates=candidates, horizon=horizon,
                              train_set=train_set, heights=heights)
    typer.echo(str(path))


@app.command("meta-train")
def meta_train(
    env: EnvOpt,
    family: FamilyOpt,
    preset: PresetOpt = "default",
    seed: SeedOpt = 0,
    out: Annotated[Optional[Path], typer.Option(help="Output directory \\[default: runs/meta-train/ENV-FAMILY-PRESET-sSEED].")] = None,
    iterations: Annotated[Optional[int], typer.Option(help="Override the preset's number of MBRL iterations.")] = None,
    epochs: Annotated[Optional[int], typer.Option(help="Override the preset's epochs per iteration.")] = None,
    prior_epochs: Annotated[Optional[int], typer.Option("--prior-epochs", help="The MAML prior's epochs per iteration \\[default: the preset's; paper: the same as --epochs].")] = None,
    prior_init: Annotated[Optional[Literal["random", "plain"]], typer.Option("--prior-init", help="The prior's weights at iteration 0: random (paper) or the plain model's, trained first \\[default: the preset's].")] = None,
    random_steps: Annotated[Optional[int], typer.Option("--random-steps", help="Random-action transitions collected at iteration 0 \\[default: the preset's; paper: one iteration's, 2400].")] = None,
    first_order: Annotated[bool, typer.Option("--first-order", help="First-order MAML (default: second order).")] = False,
    precision: Annotated[Optional[Literal[("auto", *PRECISIONS)]], typer.Option(help="Planner precision for on-policy collection: fp32, bf16 or auto (bf16 where the CPU has a native bf16 matmul) \\[default: the preset's].")] = None,
    inner_lr: Annotated[Optional[float], typer.Option("--inner-lr", help="MAML inner step η, recorded in the prior and used online by default \\[default: the preset's].")] = None,
    k: Annotated[Optional[int], typer.Option("--k", help="Support window K, transitions \\[default: the preset's, 16].")] = None,
    m: Annotated[Optional[int], typer.Option("--m", help="Query window M, transitions \\[default: the preset's, 16].")] = None,
    inner_step: Annotated[Optional[Literal["fixed", "learned"]], typer.Option("--inner-step", help="fixed (η) or learned (one step size per parameter tensor, meta-learned from η) \\[default: the preset's].")] = None,
    inner_max_grad_norm: Annotated[Optional[float], typer.Option("--inner-max-grad-norm", help="Clip each window's inner gradient to this L2 norm, as the online steps' --max-grad-norm \\[default: the preset's; paper: no clip].")] = None,
    plain_epochs: Annotated[Optional[Literal["last", "best-val"]], typer.Option("--plain-epochs", help="Plain model after each iteration: the last epoch (paper) or the one with the lowest held-out loss \\[default: the preset's].")] = None,
    heights: HeightsOpt = None,
    train_set: TrainSetOpt = None,
    score: ScoreOpt = None,
    planner: PlannerOpt = None,
    candidates: CandidatesOpt = None,
    horizon: HorizonOpt = None,
    device: DeviceOpt = "cpu",
    threads: ThreadsOpt = None,
    tensorboard: Annotated[Optional[Path], typer.Option(help="Also log epoch losses and adaptation ratios for TensorBoard in this folder.")] = None,
) -> None:
    """Meta-train a MAML prior and a plain MBRL model inside the model-based RL loop (paper Sec. 6); resumes an interrupted run."""
    check_env(env, family)  # an unknown --train-set is refused by meta_train, before anything is written
    use_threads(threads)
    for name, value in (("iterations", iterations), ("epochs", epochs), ("prior-epochs", prior_epochs),
                        ("random-steps", random_steps), ("k", k), ("m", m)):
        check_positive(name, value)
    check_k(k)
    check_seed(seed)
    from mole_cli.config import meta_train_config
    from mole_cli.runtime import check_device
    from mole_cli.stages.metatrain import meta_train as run

    check_planning(candidates, horizon)
    check_lr("inner-lr", inner_lr)
    check_lr("inner-max-grad-norm", inner_max_grad_norm)
    cfg = meta_train_config(env, family, preset, seed=seed, iterations=iterations, epochs=epochs, prior_epochs=prior_epochs,
                            prior_init=prior_init, random_steps=random_steps, first_order=first_order or None,
                            precision=precision,  # auto is resolved by the config, like the preset's own
                            inner_lr=inner_lr, inner_step=inner_step, inner_max_grad_norm=inner_max_grad_norm, k=k, m=m, plain_epochs=plain_epochs,
                            train_set=train_set, heights=heights, score=score, planner=planner, n_candidates=candidates, horizon=horizon, device=check_device(device))
    out = out or Path("runs/meta-train") / f"{env}-{family}-{preset}-s{seed}"
    if tensorboard is not None and tensorboard.exists() and not tensorboard.is_dir():
        raise MoleError(f"--tensorboard {tensorboard} is a file; give a folder")
    path = run(cfg, out, tensorboard=tensorboard)
    typer.echo(str(path))


@app.command()
def trial(
    ctx: typer.Context,
    env: Annotated[Optional[str], typer.Option("--env", help="Robot: cheetah, crawler or point (required unless --config).")] = None,
    schedule: Annotated[Optional[str], typer.Option(help="Named schedule (e.g. alternate500, sign-negative, basin, crippled) or a custom string like normal:500,sign-negative:500 (required unless --config).")] = None,
    method: Annotated[str, typer.Option(help="mole, kshot, continued, mbrl or mbrl-online.")] = "mole",
    seed: SeedOpt = 0,
    preset: PresetOpt = "default",
    prior: Annotated[Optional[Path], typer.Option(help="MAML prior (.safetensors) \\[default: the one shipped for ENV-FAMILY].")] = None,
    plain: Annotated[Optional[Path], typer.Option(help="Plain MBRL model (.safetensors) \\[default: the one shipped for ENV-FAMILY].")] = None,
    steps: Annotated[Optional[int], typer.Option(help="Control steps after the warm-up \\[default: the schedule's length].")] = None,
    family: Annotated[Optional[str], typer.Option(help="Family, when a custom schedule string is ambiguous.")] = None,
    precision: PrecisionOpt = "fp32",
    mixture: Annotated[str, typer.Option(help="MOLe mixture settings as key=value pairs, e.g. likelihood=temperature,temperature=0.02,crp_window=20,max_components=5,em_iters=2 (the original code's choices), or a named mixture, e.g. detecting,sigma2=2 (detecting: the change detector with adapt_from_change, docs/results/gains.md). Keys: alpha, lr, likelihood, temperature, sigma2, crp_window, crp_forget, max_components, em_iters, proposal_lr, min_update_prob, score_window, proposal_window, proposal_steps, active_rule, holdout, max_grad_norm, m_steps, optimizer, anchor, detector, cusum_threshold, cusum_ratio, cusum_rate, cusum_relative, adapt_from_change.")] = "",
    score: ScoreOpt = None,
    planner: PlannerOpt = None,
    candidates: CandidatesOpt = None,
    horizon: HorizonOpt = None,
    lr: Annotated[Optional[float], typer.Option("--lr", help="Online step size of every adapting method \\[default: the model's training η].")] = None,
    k: Annotated[Optional[int], typer.Option("--k", help="Transitions per online update \\[default: the model's training K].")] = None,
    online_steps: OnlineStepsOpt = None,
    online_optimizer: OnlineOptimizerOpt = None,
    online_anchor: OnlineAnchorOpt = None,
    heights: HeightsOpt = None,
    max_grad_norm: MaxGradNormOpt = None,
    adapt: AdaptOpt = None,
    gain_lr: GainLrOpt = None,
    out: Annotated[Optional[Path], typer.Option(help="Output directory \\[default: runs/trial/ENV-SCHEDULE-METHOD-sSEED].")] = None,
    device: DeviceOpt = "cpu",
    threads: ThreadsOpt = None,
    force: ForceOpt = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the run's summary.json (with its path) instead of the table.")] = False,
    config: Annotated[Optional[Path], typer.Option("--config", help="Rerun a recorded trial exactly: its config.json, summary.json or run directory (then only --out, --force, --json and --threads may be given).")] = None,
) -> None:
    """Run one online-adaptation trial and write run.mcap, steps.parquet, summary.json and config.json."""
    if config is not None:
        from mole_cli.stages.trial import rerun_trial_command

        check_only_given(ctx, "config", {"config", "out", "force", "json_out", "threads"})
        use_threads(threads)
        rerun_trial_command(config, out, force, json_out)
        return
    if env is None or schedule is None:
        raise MoleError(f"missing option {'--env' if env is None else '--schedule'} (or --config FILE to rerun a recorded trial)")
    spec = check_env(env)
    use_threads(threads)
    fam = spec.schedule_family(schedule, family)
    spec.schedule(schedule, fam)  # validates the string
    from mole_cli.online.methods import model_kind
    from mole_cli.stages.trial import default_trial_dir, run_trial_command

    model_kind(method)  # refuses an unknown method, naming the valid ones
    check_steps(steps)
    check_seed(seed)
    check_planning(candidates, horizon, device)
    mixture_settings = check_online(method, lr, gain_lr, k, online_steps, max_grad_norm, mixture, online_optimizer,
                                    online_anchor, adapt)
    out = out or default_trial_dir(env, schedule, method, seed)
    run_trial_command(env=env, family=fam, schedule=schedule, method=method, seed=seed, preset=preset,
                      prior=prior, plain=plain, steps=steps, precision=resolve_precision(precision, device), out=out,
                      device=device, force=force, mixture=mixture_settings, as_json=json_out,
                      overrides={"score": score, "lr": lr, "k": k, "online_steps": online_steps, "planner": planner,
                                 "n_candidates": candidates, "horizon": horizon, "adapt": adapt, "gain_lr": gain_lr,
                                 "max_grad_norm": max_grad_norm, "online_optimizer": online_optimizer,
                                 "online_anchor": online_anchor, "heights": heights})


@app.command()
def compare(
    ctx: typer.Context,
    env: Annotated[str, typer.Option("--env", help="Robot: cheetah, crawler or point.")] = "cheetah",
    schedules: Annotated[Optional[str], typer.Option(help="Comma-separated schedules (semicolon-separated when custom strings hold commas) \\[default: the env's paper schedules: cheetah sign-negative,alternate500,alternate100,basin,hill,steep,landscape; crawler crippled,alternate500,walk-turn-cripple].")] = None,
    methods: Annotated[str, typer.Option(help="Comma-separated methods.")] = "mole,kshot,continued,mbrl,mbrl-online",
    seeds: Annotated[int, typer.Option(help="Seeds per env x schedule x method (seeds 0..N-1).")] = 3,
    steps: Annotated[Optional[int], typer.Option(help="Control steps per trial \\[default: each schedule's length].")] = None,
    workers: Annotated[Optional[int], typer.Option(help="Worker processes \\[default: one per core].")] = None,
    threads: Annotated[int, typer.Option(help="Torch threads per trial; fixed so results do not depend on --workers.")] = 1,
    preset: PresetOpt = "default",
    prior: Annotated[Optional[Path], typer.Option(help="MAML prior for every trial \\[default: the shipped one per family].")] = None,
    plain: Annotated[Optional[Path], typer.Option(help="Plain MBRL model for every trial \\[default: the shipped one per family].")] = None,
    planner: PlannerOpt = None,
    candidates: CandidatesOpt = None,
    horizon: HorizonOpt = None,
    score: ScoreOpt = None,
    precision: PrecisionOpt = "fp32",
    mixture: Annotated[str, typer.Option(help="MOLe mixture settings as key=value pairs (see `mole trial --help`).")] = "",
    online_steps: OnlineStepsOpt = None,
    online_optimizer: OnlineOptimizerOpt = None,
    online_anchor: OnlineAnchorOpt = None,
    heights: HeightsOpt = None,
    max_grad_norm: MaxGradNormOpt = None,
    adapt: AdaptOpt = None,
    gain_lr: GainLrOpt = None,
    lr: Annotated[Optional[float], typer.Option("--lr", help="Online step size of every adapting method \\[default: each model's training η].")] = None,
    k: Annotated[Optional[int], typer.Option("--k", help="Transitions per online update \\[default: each model's training K].")] = None,
    out: Annotated[Optional[Path], typer.Option(help="Output directory \\[default: runs/compare/ENV-SCHEDULES].")] = None,
    device: DeviceOpt = "cpu",
    force: Annotated[bool, typer.Option("--force", help="Run every trial again, even the finished ones.")] = False,
    config: Annotated[Optional[Path], typer.Option("--config", help="Rerun a recorded sweep: its compare.json or directory (then only --out, --workers, --executor, --ray-address and --force may be given).")] = None,
    executor: Annotated[Literal["pool", "ray"], typer.Option(help="pool (worker processes here) or ray (Ray tasks: a local Ray, or the cluster at --ray-address).")] = "pool",
    ray_address: Annotated[Optional[str], typer.Option("--ray-address", help="With --executor ray: auto or HOST:PORT of a running cluster \\[default: start a local Ray].")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print {out, results: one object per trial} as JSON instead of the tables.")] = False,
) -> None:
    """Run every env x schedule x method x seed trial, skipping finished ones, and summarise them (results.parquet, summary.md, figures, compare.json)."""
    if config is not None:
        from mole_cli.stages import compare as stage

        check_only_given(ctx, "config", {"config", "out", "workers", "force", "executor", "ray_address", "json_out"})
        sweep = stage.load_compare_config(config)
        out = out or sweep["out"]
        df = stage.run_compare(**{**sweep, "out": out}, workers=workers, force=force, executor=executor,
                               ray_address=ray_address, echo=not json_out)
        stage.echo_results(out, df, json_out)
        return
    spec = check_env(env)
    check_planning(candidates, horizon, device)
    from mole_cli.stages import compare as stage

    schedules = ",".join(spec.paper_schedules) if schedules is None else schedules
    mixture_settings = check_online(split_methods(methods), lr, gain_lr, k, online_steps, max_grad_norm, mixture,
                                    online_optimizer, online_anchor, adapt)
    if out is None:
        out = Path("runs/compare") / (f"{env}-" + "+".join(stage.schedule_slug(s) for s in stage.split_schedules(schedules)))
    for p in (prior, plain):
        if p is not None and not p.exists():
            raise MoleError(f"model file {p} does not exist")
    df = stage.run_compare(
        env=env, schedules=schedules, methods=methods, seeds=seeds, steps=steps, workers=workers, threads=threads,
        out=out, preset=preset, prior=prior, plain=plain, precision=resolve_precision(precision, device),
        mixture=mixture_settings, device=device, force=force, executor=executor, ray_address=ray_address,
        settings={"score": score, "online_steps": online_steps, "planner": planner, "n_candidates": candidates,
                  "horizon": horizon, "lr": lr, "k": k, "adapt": adapt, "gain_lr": gain_lr,
                  "max_grad_norm": max_grad_norm, "online_optimizer": online_optimizer, "online_anchor": online_anchor,
                  "heights": heights},
        echo=not json_out)
    stage.echo_results(out, df, json_out)


@app.command()
def video(run: Annotated[Path, typer.Argument(help="A finished trial's run directory.")],
          out: Annotated[Optional[Path], typer.Option(help="Output MP4 \\[default: RUN/video.mp4].")] = None,
          fps: Annotated[int, typer.Option(help="Frames per second; steps are sampled to play in real time.")] = 25,
          width: Annotated[int, typer.Option(help="Scene width in pixels.")] = 480,
          height: Annotated[int, typer.Option(help="Scene height in pixels (a caption strip is added below).")] = 320,
          force: Annotated[bool, typer.Option("--force", help="Overwrite an existing video.")] = False) -> None:
    """Replay a finished trial from its artefacts as an MP4 with a caption strip (time, task, component, return)."""
    from mole_cli.report.video import render_video

    path, frames = render_video(run, out, fps, (width, height), overwrite=force)
    typer.echo(str(path))
    print(f"{frames} frames at {fps} fps", file=sys.stderr)


@app.command()
def info(file: Annotated[Path, typer.Argument(help="A .mcap, .parquet or .safetensors file, or a run folder (trial, meta-train or compare) or its JSON file.")],
         json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False) -> None:
    """Say what a file or run folder holds and whether it is whole (exit 1 when it is not)."""
    from rich.console import Console

    from mole_cli.io.inspect import describe, render
    from mole_cli.io.inspect_run import describe_run, run_kind

    if file.suffix == ".json" and file.is_file() and run_kind(file.parent):
        file = file.parent  # a run's config.json, summary.json, state.json or compare.json: the run
    desc = describe_run(file) if file.is_dir() else describe(file)
    if json_out:
        typer.echo(json.dumps(desc.to_json()))
    else:
        Console().print(render(desc))
    if not desc.ok:
        raise typer.Exit(1)


def main(argv: list[str] | None = None) -> None:
    """Entry point: one-line errors with exit code 2, never a traceback for user mistakes."""
    try:
        result = app(args=argv, prog_name="mole", standalone_mode=False)
        sys.exit(result if isinstance(result, int) else 0)
    except MoleError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(err.exit_code)
    except typer.Exit as err:
        if err.exit_code == 130:  # Typer turns Ctrl-C into Exit(130) before it reaches us
            print("error: interrupted", file=sys.stderr)
        sys.exit(err.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as err:
        # Click-style usage errors (Typer vendors Click from 0.25 on, so match by shape).
        if not (hasattr(err, "format_message") and isinstance(getattr(err, "exit_code", None), int)):
            raise
        if type(err).__name__ == "NoArgsIsHelpError" and getattr(err, "ctx", None) is not None:
            print(err.ctx.get_help())
            sys.exit(0)
        print("error: " + usage_line(" ".join(err.format_message().split())), file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()

"""`mole compare`: every env x schedule x method x seed trial, then one table of what happened.

The sweep is a list of trial configs. Trials run in a pool of worker processes (spawned, so torch
starts clean in each) with a fixed number of torch threads per trial: a trial's numbers depend on
its config alone, never on how many workers ran beside it. A trial directory whose `summary.json`
exists and matches the trial's config is finished and skipped, so an interrupted sweep resumes; any
other directory is half-written and is run again (`RunWriter` clears it first).

Output (docs/FORMATS.md 4): `trials/<run>/` per trial, `results.parquet` (one row per trial: the
summary fields plus what the mixture did), `summary.md` (mean ± std per schedule and method, and
per-segment returns so forgetting shows), `figures/returns.png` and `figures/cumulative.png`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing
import os
import re
import signal
import threading
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from mole_cli.config import TrialConfig
from mole_cli.errors import MoleError
from mole_cli.io.artefacts import (
    COMPARE_CONFIG_NAME,
    RESULTS_NAME,
    TRIALS_DIR,
    read_summary,
)
from mole_cli.io.outdir import check_run_folder
from mole_cli.options import check_steps, check_threads, split_methods, split_schedules
from mole_cli.planning.gait import check_planner_family
from mole_cli.report.tables import print_summary, summary_markdown
from mole_cli.runtime import (
    atomic_write_bytes,
    atomic_write_json,
    check_writable_dir,
    read_config_file,
)
from mole_cli.stages.sweep_results import Trial, collect_results, write_results

SUMMARY_MD = "summary.md"
#: The most trials one sweep plans (each is a process-second at least; 100,000 is days on a laptop).
MAX_TRIALS = 100_000


def schedule_slug(schedule: str) -> str:
    """A directory-safe name: a preset's own name, or `custom-<hash>` for a custom string."""
    if re.fullmatch(r"[A-Za-z0-9_.-]+", schedule):
        return schedule
    return "custom-" + hashlib.sha1(schedule.encode()).hexdigest()[:10]


def echo_results(out: Path, df: pd.DataFrame, as_json: bool) -> None:
    """``mole compare --json``'s output: {out, results: one object per trial}."""
    if as_json:
        import typer

        typer.echo(f'{{"out": {json.dumps(str(out))}, "results": {df.to_json(orient="records")}}}')


def trial_dir(root: Path, cfg: TrialConfig) -> Path:
    return root / TRIALS_DIR / f"{cfg.env}-{schedule_slug(cfg.schedule)}-{cfg.method}-s{cfg.seed}"


def is_finished(trial: Trial) -> bool:
    """True when the directory holds this very trial, finished; a different finished trial is refused."""
    try:
        summary = read_summary(trial.out)
    except MoleError:
        return False  # unreadable summary: not trusted, redone
    if summary is None:
        return False
    diff = trial.config.differences(summary.get("config") or "{}")
    if diff and not (set(diff) <= {"prior", "plain"} and _same_model_file(trial.config, summary)):
        named = "; ".join(f"{k}: {old!r} recorded, {new!r} now" for k, (old, new) in list(diff.items())[:3])
        raise MoleError(f"{trial.out} holds a finished trial with other settings ({named}); choose another "
                        f"--out, or pass --force to run the sweep again")
    return True


def _same_model_file(cfg: TrialConfig, summary: dict) -> bool:
    """Whether the model file this trial would load has the digest of the one the recorded trial
    ran on: the same trial with its files elsewhere (a moved checkout, another clone or worktree).
    The model its method does not load does not matter."""
    from mole_cli.io.checkpoint import file_digest
    from mole_cli.online.methods import model_kind

    used = cfg.prior if model_kind(cfg.method) == "prior" else cfg.plain
    return bool(used) and Path(used).is_file() and summary.get("prior_digest") == file_digest(used)


_STOP: Any = None  # in a worker: the sweep's stop event (set on Ctrl-C: start no further trial)


def _init_worker(threads: int, stop: Any = None) -> None:
    global _STOP
    _STOP = stop
    os.environ["MOLE_THREADS"] = str(threads)
    os.environ["MOLE_QUIET"] = "1"
    # An idle worker ignores Ctrl-C (no traceback from the pool's plumbing); a running trial
    # takes it as KeyboardInterrupt and closes its run.mcap whole (see _run_one).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_one(config_json: str, out: str) -> dict[str, Any]:
    """Worker: one trial, by value (a config survives pickling as JSON; paths as strings)."""
    from mole_cli.stages.trial import run_trial

    cfg = TrialConfig(**json.loads(config_json))
    if _STOP is not None and _STOP.is_set():
        raise KeyboardInterrupt  # handed to this worker before the sweep was interrupted: never started
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run_trial(cfg, Path(out), force=True, show_progress=False).summary
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class Interrupted(MoleError):
    """Ctrl-C during a sweep: what finished is kept, and the same command resumes."""

    exit_code = 130

    @classmethod
    def after(cls, finished: int, total: int) -> "Interrupted":
        return cls(f"interrupted: {finished} of {total} trials to run finished and are kept; "
                   "rerun the same command to run the rest")


EXECUTORS = ("pool", "ray")


def _failure_line(trial: Trial, err: BaseException) -> str:
    return f"{trial.out.name}: {' '.join(str(err).split()) or type(err).__name__}"


def unfinished(trials: Sequence[Trial], force: bool = False) -> list[Trial]:
    """The trials to run: all with ``force``, else those not finished (a finished trial with other
    settings is refused here, so call this before writing anything)."""
    return [t for t in trials if force or not is_finished(t)]


def run_sweep(todo: Sequence[Trial], workers: int, threads: int,
              executor: str = "pool", ray_address: str | None = None) -> tuple[int, list[str]]:
    """Run ``todo`` (see :func:`unfinished`); returns (number run, failure lines)."""
    from mole_cli.progress import progress

    failures: list[str] = []
    if not todo:
        return 0, failures
    if executor == "ray":
        from mole_cli.stages.ray_executor import run_on_ray

        finished = [0]
        with progress() as bar:
            task = bar.add_task(f"compare: {len(todo)} trials on Ray", total=len(todo))

            def on_done(trial: Trial, err: BaseException | None) -> None:
                if err is None:
                    finished[0] += 1
                else:
                    failures.append(_failure_line(trial, err))
                bar.advance(task)

            try:
                run_on_ray(todo, threads, ray_address, on_done)
            except KeyboardInterrupt:
                raise Interrupted.after(finished[0], len(todo)) from None
        return len(todo), failures
    with _sigterm_as_interrupt():
        return _run_pool(todo, workers, threads, failures)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (``kill``, ``timeout``, a batch scheduler) stops the sweep as Ctrl-C does: without
    this the parent dies alone and its spawned workers run on, orphaned, writing trials."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_pool(todo: Sequence[Trial], workers: int, threads: int, failures: list[str]) -> tuple[int, list[str]]:
    from mole_cli.progress import progress

    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    with progress() as bar, ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=context,
                                                initializer=_init_worker, initargs=(threads, stop)) as pool:
        task = bar.add_task(f"compare: {len(todo)} trials on {workers} worker{'s' if workers > 1 else ''}",
                            total=len(todo))
        pending: dict[Future, Trial] = {pool.submit(_run_one, t.config.to_json(), str(t.out)): t for t in todo}
        finished = 0
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    trial = pending.pop(future)
                    try:
                        future.result()
                        finished += 1
                    except BrokenProcessPool:
                        raise MoleError("a compare worker died (killed, or out of memory); rerun the same "
                                        "command to finish the missing trials") from None
                    except Exception as err:  # one bad trial does not stop the sweep
                        failures.append(_failure_line(trial, err))
                    bar.advance(task)
        except KeyboardInterrupt:
            stop.set()  # trials already handed to a worker (the pool queues one ahead) do not start
            for future in pending:
                future.cancel()  # queued trials never start
            # Running trials stop at their next step, closing run.mcap whole. A Ctrl-C in a
            # terminal reaches them too; a signal sent to this process alone is passed on.
            for process in list(getattr(pool, "_processes", {}).values()):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(process.pid, signal.SIGINT)
            pool.shutdown(wait=True, cancel_futures=True)
            raise Interrupted.after(finished, len(todo)) from None
        except BaseException:
            for future in pending:
                future.cancel()
            raise
    return len(todo), failures


class TrialsFailed(MoleError):
    """Some trials of a sweep raised; the others finished and are summarised (exit code 1)."""

    exit_code = 1


def plan_sweep(*, env: str, schedules: str, methods: str, seeds: int, steps: int | None, out: Path,
               preset: str, prior: Path | None, plain: Path | None, precision: str,
               mixture: dict[str, Any] | None, device: str = "cpu",
               settings: dict[str, Any] | None = None) -> list[Trial]:
    """Validate every input and the models, then list the trials (schedule, method, seed order).
    ``settings``: further trial settings (score, online_steps, ...); None values keep the preset's."""
    import tasks
    from mole_cli.config import trial_config
    from mole_cli.io.checkpoint import load_model
    from mole_cli.online.methods import model_kind
    from mole_cli.stages.models import shipped_model
    from mole_cli.stages.trial import resolve_trial

    spec = tasks.ENVS[env]
    names = split_schedules(schedules)
    method_list = split_methods(methods)
    if seeds < 1:
        raise MoleError(f"--seeds must be a positive integer, got {seeds}")
    if seeds * len(method_list) * len(names) > MAX_TRIALS:
        raise MoleError(f"--seeds {seeds:,} makes {seeds * len(method_list) * len(names):,} trials (methods x "
                        f"schedules x seeds); a sweep runs at most {MAX_TRIALS:,}")
    check_steps(steps)
    families = {name: spec.schedule_family(name) for name in names}
    resolved = {name: spec.schedule(name, families[name]) for name in names}  # validates custom strings
    if (prior or plain) and len(set(families.values())) > 1:
        raise MoleError(f"--prior/--plain give one model, but the schedules span families "
                        f"{', '.join(sorted(set(families.values())))}; compare one family at a time")
    # The models the methods need, plus any given: a given one is checked and recorded even when
    # no method here uses it, so trials match those of a sweep with the same models and more methods.
    kinds = {model_kind(m) for m in method_list} | {k for k, given in (("prior", prior), ("plain", plain)) if given}
    models: dict[tuple[str, str], Path] = {}
    gaits = {}
    for family in sorted(set(families.values())):
        probe = spec.make(family)
        gaits[family] = probe.action_family()
        for kind in sorted(kinds):
            given = prior if kind == "prior" else plain
            path = Path(given) if given else shipped_model(env, family, "prior" if kind == "prior" else "mbrl")
            load_model(path, expect_env=env, expect_family=family, expect_obs_dim=probe.observation_space.shape[0],
                       expect_action_dim=probe.action_space.shape[0])  # a one-line error before any trial runs
            models[(family, kind)] = path.resolve()
        probe.close()
    trials = []
    for name in names:
        family = families[name]
        for method in method_list:
            kind = model_kind(method)
            for seed in range(seeds):
                cfg = trial_config(env=env, family=family, schedule=name, method=method, seed=seed, preset=preset,
                                   steps=steps or resolved[name].steps, precision=precision,
                                   prior=str(models.get((family, "prior"), "")),
                                   plain=str(models.get((family, "plain"), "")), mixture=dict(mixture or {}),
                                   device=device, **(settings or {}))
                cfg = resolve_trial(cfg)
                check_planner_family(cfg.planner, gaits[family])
                trials.append(Trial(cfg, trial_dir(out, cfg)))
    return trials


def run_compare(*, env: str, schedules: str, methods: str, seeds: int, steps: int | None, workers: int | None,
                threads: int, out: Path, preset: str = "default", prior: Path | None = None,
                plain: Path | None = None, precision: str = "fp32", mixture: dict[str, Any] | None = None,
                device: str = "cpu", force: bool = False, echo: bool = True,
                settings: dict[str, Any] | None = None, executor: str = "pool",
                ray_address: str | None = None) -> pd.DataFrame:
    """`mole compare`: plan, run the missing trials, write results.parquet, summary.md and figures."""
    from mole_cli.report import plots

    if workers is not None and workers < 1:
        raise MoleError(f"--workers must be a positive integer, got {workers}")
    check_threads(threads)
    if executor not in EXECUTORS:
        raise MoleError(f"unknown executor {executor!r}; valid choices: {', '.join(EXECUTORS)}")
    if ray_address is not None and executor != "ray":
        raise MoleError(f"--ray-address only applies to --executor ray (the {executor} executor runs here)")
    from mole_cli.stages.ray_executor import check_ray_address

    check_ray_address(ray_address)
    workers = workers or max(1, os.cpu_count() or 1)
    trials = plan_sweep(env=env, schedules=schedules, methods=methods, seeds=seeds, steps=steps, out=out,
                        preset=preset, prior=prior, plain=plain, precision=precision, mixture=mixture,
                        device=device, settings=settings)
    sweep = {"env": env, "schedules": schedules, "methods": methods, "seeds": seeds, "steps": steps,
             "threads": threads, "preset": preset, "prior": None if prior is None else str(prior),
             "plain": None if plain is None else str(plain), "precision": precision, "mixture": mixture or {},
             "device": device, "settings": settings or {}, "out": str(out)}
    check_run_folder(out, "compare")
    check_writable_dir(out / TRIALS_DIR)
    todo = unfinished(trials, force)
    atomic_write_json(out / COMPARE_CONFIG_NAME, sweep)
    ran, failures = run_sweep(todo, workers, threads, executor, ray_address)
    df = collect_results(trials)
    missing = len(trials) - len(df)
    if len(df):
        write_results(df, out / RESULTS_NAME, sweep)
        title = f"mole compare: {env}, {len(trials)} trials"
        atomic_write_bytes(out / SUMMARY_MD, summary_markdown(df, title, missing).encode())
        plots.save_figure(plots.returns_figure(df).figure, out / "figures" / "returns.png")
        curves = plots.trial_curves([t.out for t in trials])
        plots.save_figure(plots.cumulative_figure(curves).figure, out / "figures" / "cumulative.png")
        if echo:
            print_summary(df)
    if echo:
        print(f"trials: {len(trials)} in the sweep, {len(trials) - ran} already finished, {ran} run, "
              f"{len(failures)} failed")
        print(str(out / RESULTS_NAME) if len(df) else f"{out}: no finished trials")
    if failures:
        raise TrialsFailed(f"{len(failures)} trial(s) failed: {'; '.join(failures[:3])}"
                           f"{' ...' if len(failures) > 3 else ''}; rerun the same command to retry them")
    return df


def load_compare_config(path: Path) -> dict[str, Any]:
    """The arguments a sweep recorded (its ``compare.json``, or the compare directory)."""
    path = Path(path)
    if path.is_dir():
        path = path / COMPARE_CONFIG_NAME
    sweep = read_config_file(path)
    keys = {"env", "schedules", "methods", "seeds", "steps", "threads", "preset", "prior", "plain",
            "precision", "mixture", "device", "settings", "out"}
    if not isinstance(sweep, dict) or set(sweep) != keys:
        raise MoleError(f"{path} is not a compare config (the compare.json that mole compare writes)")
    for key in ("prior", "plain", "out"):
        sweep[key] = None if sweep[key] is None else Path(sweep[key])
    return sweep

"""Fault injection: kills at random moments, numerical blow-ups, bad output paths, long runs, no pickle."""

import json
import os
import random
import re
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from mole_cli.cli import main
from mole_cli.config import WORKING_MIXTURE, meta_train_config, trial_config
from mole_cli.io.artefacts import RunMeta, RunWriter
from mole_cli.io.checkpoint import load_model
from mole_cli.stages.metatrain import meta_train
from mole_cli.stages.trial import run_trial, trial_steps

ROOT = Path(__file__).resolve().parents[1]
QUICK = dict(iterations=3, epochs=3, steps_per_iteration=96, tasks_per_iteration=3)
SHORT = bool(os.environ.get("MOLE_SLOW_SHORT"))


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    out = tmp_path_factory.mktemp("models") / "point"
    meta_train(meta_train_config("point", "switch", "test", **QUICK), out)
    return out


def _trial(models, tmp_path, method, steps=60, name=None, **extra):
    tc = trial_config(env="point", family="switch", schedule="aba", method=method, seed=0, preset="test",
                      steps=steps, prior=str(models / "prior.safetensors"), plain=str(models / "mbrl.safetensors"),
                      **extra)
    return run_trial(tc, tmp_path / (name or method), show_progress=False)


def _events(run_dir):
    table = pq.read_table(run_dir / "steps.parquet", columns=["t", "events"]).to_pylist()
    in_parquet = [(r["t"], e) for r in table for e in r["events"]]
    with open(run_dir / "run.mcap", "rb") as f:
        in_mcap = [(json.loads(m.data)["t"], json.loads(m.data)["event"])
                   for _, _, m in make_reader(f).iter_messages(topics=["/mole/event"])]
    return in_parquet, in_mcap


# --- numerical faults ----------------------------------------------------------------------------

@pytest.mark.parametrize("method, extra, fragment", [
    # proposal_lr 0: a new-task proposal is θ* itself, so planning stays on θ* throughout
    ("mole", {"mixture": {"lr": 1e30, "proposal_lr": 0.0}}, "non-finite after the M step; update rolled back"),
    ("continued", {"lr": 1e30}, "continued update non-finite; rolled back"),
    ("mbrl-online", {"lr": 1e30}, "mbrl-online update non-finite; rolled back"),
    ("kshot", {"lr": 1e30}, "k-shot adaptation non-finite; planning with the prior"),
])
def test_blown_up_update_is_rolled_back_recorded_and_the_trial_goes_on(models, tmp_path, method, extra, fragment):
    res = _trial(models, tmp_path, method, **extra)
    assert res.summary["steps"] == 60 and (res.out / "summary.json").exists()
    in_parquet, in_mcap = _events(res.out)
    assert in_parquet and in_parquet == in_mcap  # the same events in both artefacts
    assert all(fragment in e for _, e in in_parquet)
    assert len({t for t, _ in in_parquet}) == 60  # every step's update blew up, every step said so
    steps = pq.read_table(res.out / "steps.parquet").to_pandas()
    assert steps["reward"].notna().all() and steps["x"].notna().all()
    # Rolled back every step, the method planned with its starting model throughout: same actions
    # as the fixed model of the same kind, step for step.
    base = _trial(models, tmp_path, "mbrl" if method == "mbrl-online" else "kshot", name="base",
                  **({"lr": 0.0} if method != "mbrl-online" else {}))
    ref = pq.read_table(base.out / "steps.parquet").to_pandas()
    assert (steps["reward"].to_numpy() == ref["reward"].to_numpy()).all()


def test_a_model_that_predicts_inf_over_the_horizon_is_an_event_not_a_crash(models, tmp_path):
    res = _trial(models, tmp_path, "kshot", lr=1e4)  # finite weights, exploding rollouts
    in_parquet, _ = _events(res.out)
    assert any("every candidate's predicted return is non-finite" in e for _, e in in_parquet)
    assert res.summary["steps"] == 60


# --- kills at random moments ---------------------------------------------------------------------

def _run_python(code, **kw):
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_meta_train_killed_at_random_moments_resumes_to_the_same_models(models, tmp_path):
    out = tmp_path / "killed"
    code = f"""
        from pathlib import Path
        from mole_cli.config import meta_train_config
        from mole_cli.stages.metatrain import meta_train
        meta_train(meta_train_config("point", "switch", "test", **{QUICK!r}), Path({str(out)!r}))
    """
    env = {**os.environ, "MOLE_QUIET": "1"}
    rng = random.Random(7)
    kills = 0
    for attempt in range(6):
        state = out / "state.json"
        if state.exists() and json.loads(state.read_text())["completed_iterations"] == QUICK["iterations"]:
            break
        child = _run_python(code, env=env)
        time.sleep(rng.uniform(1.5, 4.5))  # imports take ~1.5 s; an iteration well under a second
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            kills += 1
        child.wait()
        # Whatever moment the kill hit, every model file in place loads whole.
        for path in out.glob("**/*.safetensors"):
            load_model(path, expect_env="point", expect_family="switch")
        if state.exists():
            json.loads(state.read_text())
    assert kills >= 1
    meta_train(meta_train_config("point", "switch", "test", **QUICK), out)  # finish whatever is left
    for name in ("prior", "mbrl"):
        a, _, _ = load_model(models / f"{name}.safetensors")
        b, _, _ = load_model(out / f"{name}.safetensors")
        assert all((a[k] == b[k]).all() for k in a), name  # killed and resumed == never killed


def test_a_kill_during_an_atomic_save_leaves_the_old_file(tmp_path):
    target = tmp_path / "model.safetensors"
    target.write_bytes(b"the good old file")
    code = f"""
        import os, sys, time
        from pathlib import Path
        from mole_cli import runtime
        real_fsync = os.fsync
        def slow_fsync(fd):
            real_fsync(fd)
            print("writing", flush=True)
            time.sleep(60)  # killed here: the new bytes are on disk, not yet renamed into place
        runtime.os.fsync = slow_fsync
        runtime.atomic_write_bytes(Path({str(target)!r}), b"x" * 1_000_000)
    """
    child = _run_python(code)
    assert child.stdout.readline().strip() == "writing"
    os.killpg(child.pid, signal.SIGKILL)
    child.wait()
    assert target.read_bytes() == b"the good old file"
    leftovers = [p.name for p in tmp_path.iterdir() if p != target]
    assert all(p.startswith(".model.safetensors.") and p.endswith(".tmp") for p in leftovers)


# --- bad output paths ----------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["trial", "--env", "point", "--schedule", "aba", "--preset", "test", "--steps", "5"],
    ["meta-train", "--env", "point", "--family", "switch", "--preset", "test"],
    ["collect", "--env", "point", "--family", "switch", "--rollouts", "1", "--steps", "5"],
    ["compare", "--env", "point", "--schedules", "aba", "--methods", "mbrl", "--seeds", "1", "--steps", "5",
     "--preset", "test"],
])
def test_unwritable_output_is_one_line_exit_2(models, tmp_path, capsys, argv):
    blocker = tmp_path / "a-file"
    blocker.write_text("keep me")
    out = blocker / "sub"
    extra = ["--out", str(out)]
    if argv[0] in ("trial", "compare"):
        extra += ["--prior", str(models / "prior.safetensors"), "--plain", str(models / "mbrl.safetensors")]
    with pytest.raises(SystemExit) as info:
        main(argv + extra)
    err = capsys.readouterr().err
    assert info.value.code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "a-file" in err
    assert blocker.read_text() == "keep me"


@pytest.mark.parametrize("argv, kind", [
    (["trial", "--env", "point", "--schedule", "aba", "--preset", "test", "--steps", "5", "--method", "mbrl"], "trial"),
    (["meta-train", "--env", "point", "--family", "switch", "--preset", "test"], "meta-train"),
    (["compare", "--env", "point", "--schedules", "aba", "--methods", "mbrl", "--seeds", "1", "--steps", "5",
      "--preset", "test"], "compare"),
])
def test_a_run_is_never_written_among_another_runs_files(models, tmp_path, capsys, argv, kind):
    other_trial = tmp_path / "other-trial"
    _trial(models, tmp_path, "mbrl", steps=5, name="other-trial")
    source_tree = tmp_path / "tree"
    source_tree.mkdir()
    (source_tree / "README.md").write_text("keep me")
    extra = ["--plain", str(models / "mbrl.safetensors")] if kind != "meta-train" else []
    own = {"trial": other_trial, "meta-train": models}.get(kind)  # its own kind: other tests
    for out in (models, other_trial, source_tree):  # a meta-train run, a trial, unrelated files
        if out == own:
            continue
        before = _tree(out)
        with pytest.raises(SystemExit) as info:
            main(argv + extra + ["--out", str(out)])
        err = capsys.readouterr().err.strip()
        assert info.value.code == 2 and len(err.splitlines()) == 1, err
        assert f"not a {kind} run; choose a new or empty --out" in err
        assert _tree(out) == before
    main_err = "a meta-train run" if kind != "meta-train" else "a trial run"
    with pytest.raises(SystemExit):
        main(argv + extra + ["--out", str(models if kind != "meta-train" else other_trial)])
    assert main_err in capsys.readouterr().err


# --- long runs -----------------------------------------------------------------------------------

def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.slow
def test_a_long_mole_trial_keeps_memory_flat_and_components_bounded(models, tmp_path):
    """20,000 steps (ten times the paper's trials); MOLE_SLOW_SHORT runs 1,000."""
    import tasks

    steps = 1_000 if SHORT else 20_000
    checkpoint = steps // 10
    from mole_cli.stages.trial import resolve_trial

    cfg = resolve_trial(trial_config(env="point", family="switch", schedule="(normal:500,reversed:500)*20",
                                     method="mole", seed=0, preset="test", steps=steps,
                                     prior=str(models / "prior.safetensors")))
    spec = tasks.ENVS["point"]
    env = spec.make("switch", spec.schedule(cfg.schedule, "switch", steps=steps), max_steps=steps + cfg.k)
    params, model, _ = load_model(models / "prior.safetensors")
    rss = {}
    meta = RunMeta(env="point", family="switch", schedule=cfg.schedule, method="mole", seed=0, steps=steps,
                   n_segments=steps // 500, config=cfg.to_json())
    with RunWriter(tmp_path / "long", meta, start_ns=0, dt=float(env.dt)) as writer:
        for record in trial_steps(cfg, env, model, params):
            writer.write(record)
            if record.t + 1 in (checkpoint, steps):
                rss[record.t + 1] = _rss_mb()
        summary = writer.finish()
    growth = rss[steps] - rss[checkpoint]
    print(f"RSS at {checkpoint} steps: {rss[checkpoint]:.1f} MiB, at {steps}: {rss[steps]:.1f} MiB, "
          f"peak {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} MiB; "
          f"components {summary['n_components']}")
    # The per-step table kept for steps.parquet is the only thing that grows: ~0.5 KiB a step.
    assert growth < 0.002 * (steps - checkpoint) + 20, rss
    assert summary["steps"] == steps and summary["n_components"] <= 10


# --- what is loaded --------------------------------------------------------------------------------

def test_no_pickle_on_any_load_path():
    banned = re.compile(r"^\s*(import|from)\s+(pickle|cPickle|dill|joblib|cloudpickle)\b|\bpickle\.(load|loads|Unpickler)\b|torch\.load\(|"
                        r"allow_pickle\s*=\s*True|weights_only\s*=\s*False|\.read_pickle\(")
    offenders = []
    for folder in ("mole_cli", "tasks"):
        for path in (ROOT / folder).rglob("*.py"):
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if banned.search(line.split("#")[0]):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert offenders == []
    # Models are safetensors only: their header is JSON, never code.
    shipped = list((ROOT / "mole_cli" / "priors").glob("*/*.safetensors"))
    assert shipped
    for path in shipped:
        head = path.read_bytes()[:9]
        assert head[8:9] == b"{"  # 8-byte length, then the JSON header


@pytest.mark.parametrize("victim", ["data/train-iter01.parquet", "training_log.parquet",
                                    "checkpoints/iter01-prior.safetensors", "state.json"])
@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_resuming_over_a_damaged_file_is_one_line_and_touches_nothing(models, tmp_path, victim, damage):
    import shutil

    from mole_cli.errors import MoleError

    run = tmp_path / "run"
    shutil.copytree(models, run)
    state = json.loads((run / "state.json").read_text())
    state["completed_iterations"] = 2  # resume at iteration 2: reads iterations 0-1 back
    (run / "state.json").write_text(json.dumps(state))
    target = run / victim
    data = target.read_bytes()
    target.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"\x00garbage" * 64, "empty": b""}[damage])
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    with pytest.raises(MoleError) as info:
        meta_train(meta_train_config("point", "switch", "test", **QUICK), run)
    message = str(info.value)
    assert "\n" not in message and (target.name in message or "state" in message)
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


# --- one writer per folder; --force never loses the old run --------------------------------------

def _trial_argv(models, out, steps, *extra):
    return ["trial", "--env", "point", "--schedule", "aba", "--method", "mbrl", "--preset", "test",
            "--steps", str(steps), "--plain", str(models / "mbrl.safetensors"), "--out", str(out), *extra]


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != ".lock"}


def _tree(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_second_run_into_a_folder_in_use_is_refused_and_touches_nothing(models, tmp_path, capsys):
    from mole_cli.io.outdir import claim_output

    out = tmp_path / "busy"
    _trial(models, tmp_path, "mbrl", steps=20, name="busy")
    before = _files(out)
    with claim_output(out, replace=False):  # another run holds the folder
        with pytest.raises(SystemExit) as exit_info:
            main(_trial_argv(models, out, 20, "--force"))
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and len(err.splitlines()) == 1
    assert "in use by another mole run" in err and str(os.getpid()) in err
    assert _files(out) == before


def test_force_killed_mid_run_leaves_the_old_run_whole(models, tmp_path):
    out = tmp_path / "kept"
    _trial(models, tmp_path, "mbrl", steps=20, name="kept")
    before = _files(out)
    env = {**os.environ, "MOLE_QUIET": "1", "MOLE_THREADS": "1"}
    child = subprocess.Popen([sys.executable, "-m", "mole_cli", *_trial_argv(models, out, 100_000, "--force")],
                             cwd=ROOT, env=env, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    staged = []
    while time.monotonic() < deadline and not staged:
        staged = [p for p in tmp_path.glob(".kept.new-*/run.mcap") if p.stat().st_size > 2000]
        time.sleep(0.2)
    assert staged, child.stderr.read() if child.poll() is not None else "no staged run appeared"
    os.killpg(child.pid, signal.SIGKILL)
    child.wait()
    assert _files(out) == before  # the old run, byte for byte
    # A later run cleans the dead run's staging and replaces the old run once it is whole.
    main_exit = subprocess.run([sys.executable, "-m", "mole_cli", *_trial_argv(models, out, 30, "--force")],
                               cwd=ROOT, env=env, capture_output=True, text=True)
    assert main_exit.returncode == 0, main_exit.stderr
    assert json.loads((out / "summary.json").read_text())["steps"] == 30
    assert not list(tmp_path.glob(".kept.*"))


def test_run_mcap_flushes_on_wall_time_too(tmp_path):
    from mole_cli.io.run_mcap import McapRunWriter

    meta = {k: "1" for k in ("schema_version", "env", "family", "schedule", "method", "seed", "steps", "dt",
                             "config", "prior_digest")}
    writer = McapRunWriter(tmp_path / "run.mcap", meta, 0, 0.01, flush_seconds=0.05, fsync=False)
    flushes = []
    real = writer.flush
    writer.flush = lambda: (flushes.append(1), real())[1]
    writer.write_step(0, [])  # the first step always flushes
    writer.write_step(1, [])
    assert len(flushes) == 1  # 2 steps of 100, and no time has passed
    time.sleep(0.08)
    writer.write_step(2, [])
    assert len(flushes) == 2
    writer.close()


def test_trial_summary_lists_only_reached_segments_and_prints_the_path_whole(models, tmp_path, capsys):
    out = tmp_path / ("a-long-folder-name-that-makes-the-path-longer-than-eighty-characters-[b]" * 2) / "run"
    main_args = ["trial", "--env", "point", "--schedule", "normal:20,reversed:20,normal:20,reversed:20",
                 "--method", "mbrl", "--preset", "test", "--steps", "30",
                 "--plain", str(models / "mbrl.safetensors"), "--out", str(out)]
    with pytest.raises(SystemExit) as exit_info:
        main(main_args)
    assert exit_info.value.code == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == str(out)  # one line, brackets kept: a pipe gets the path as is
    table = "\n".join(printed)
    assert "reversed" in table and "2 later segment(s) of the schedule not reached in 30 steps" in table
    assert sum(1 for line in printed if " normal " in line) == 1  # the third segment (normal) never ran
    assert "task switches: 20 (reversed)" in printed  # the reached switch only
    assert "detected switches: none" in printed  # a plain model has one component


def test_trial_summary_names_detected_switches_next_to_the_true_ones(models, tmp_path, capsys):
    out = tmp_path / "run"
    main_args = ["trial", "--env", "point", "--schedule", "normal:40,reversed:40,normal:40", "--method", "mole",
                 "--preset", "test", "--prior", str(models / "prior.safetensors"), "--out", str(out)]
    with pytest.raises(SystemExit) as exit_info:
        main(main_args)
    assert exit_info.value.code == 0
    printed = capsys.readouterr().out.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task_switches"] == [[40, "reversed"], [80, "normal"]]
    steps = pq.read_table(out / "steps.parquet", columns=["active"]).column("active").to_pylist()
    expected = [[t, steps[t], steps[t] not in steps[:t]] for t in range(1, len(steps)) if steps[t] != steps[t - 1]]
    assert summary["detected_switches"] == expected
    assert "task switches: 40 (reversed), 80 (normal)" in printed
    detected = next(line for line in printed if line.startswith("detected switches: "))
    if expected:
        t, c, new = expected[0]
        assert detected.startswith(f"detected switches: {t} ({'new' if new else 'reused'} component {c})")
    else:
        assert detected == "detected switches: none"


def test_help_shows_defaults(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")  # one line per option: no wrapping inside a default
    with pytest.raises(SystemExit):
        main(["trial", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "[default: the schedule's length]" in text and "[default: mole]" in text


def test_trial_and_info_print_json_when_asked(models, tmp_path, capsys):
    out = tmp_path / "json-run"
    with pytest.raises(SystemExit) as exit_info:
        main(["trial", "--env", "point", "--schedule", "aba", "--method", "mbrl", "--preset", "test", "--steps", "15",
              "--plain", str(models / "mbrl.safetensors"), "--out", str(out), "--json"])
    assert exit_info.value.code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["out"] == str(out) and summary["steps"] == 15
    assert summary["return"] == json.loads((out / "summary.json").read_text())["return"]
    with pytest.raises(SystemExit) as exit_info:
        main(["info", str(out / "run.mcap"), "--json"])
    assert exit_info.value.code == 0
    described = json.loads(capsys.readouterr().out)
    assert described["kind"] == "mcap" and described["whole"] is True
    assert any(f["key"] == "messages" or "message" in f["key"] for f in described["fields"])


# --- generated inputs: every one runs or is one line and exit 2 -----------------------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_NUMBERS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e400", "abc", ""]),
                     st.floats(-10, 10, allow_nan=False).map(lambda v: f"{v:g}"),
                     st.integers(-3, 30).map(str))
_MIXTURE = st.lists(st.tuples(st.sampled_from(["alpha", "lr", "temperature", "sigma2", "crp_window",
                                               "max_components", "em_iters", "proposal_lr", "likelihood", "bogus"]),
                              _NUMBERS), max_size=3).map(lambda kv: ",".join(f"{k}={v}" for k, v in kv))
_SCHEDULE = st.lists(st.tuples(st.sampled_from(["normal", "reversed", "nosuch"]),
                               st.sampled_from(["3", "5", "0", "-2", "2.5", "99999999999999999999", "x"])),
                     min_size=1, max_size=3).map(lambda items: ",".join(f"{n}:{v}" for n, v in items))
_STEPS = st.one_of(st.none(), st.integers(1, 6), st.sampled_from([0, -5, 10**7, 10**20]))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mixture=_MIXTURE, schedule=_SCHEDULE, steps=_STEPS)
def test_generated_settings_run_or_are_one_line_exit_2(models, tmp_path, capsys, mixture, schedule, steps):
    out = tmp_path / f"run-{abs(hash((mixture, schedule, steps)))}"
    argv = ["trial", "--env", "point", "--schedule", schedule, "--method", "mole", "--preset", "test",
            "--prior", str(models / "prior.safetensors"), "--mixture", mixture, "--out", str(out)]
    if steps is not None:
        argv += ["--steps", str(steps)]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    captured = capsys.readouterr()
    if exit_info.value.code == 0:
        assert json.loads((out / "summary.json").read_text())["steps"] >= 1
    else:
        assert exit_info.value.code == 2, captured.err
        assert len(captured.err.strip().splitlines()) == 1 and "Traceback" not in captured.err, captured.err
        assert not out.exists()  # refused before anything was written


def test_progress_prints_plain_periodic_lines_when_stderr_is_not_a_terminal(monkeypatch, capsys):
    import io

    from mole_cli.progress import LineProgress, progress

    monkeypatch.delenv("MOLE_QUIET", raising=False)
    with progress() as bar:
        assert isinstance(bar, LineProgress)  # pytest's captured stderr is no terminal
    stream = io.StringIO()
    bar = LineProgress(stream, every=3600.0)
    task = bar.add_task("trial point normal mole", total=3)
    hidden = bar.add_task("hidden", total=1, visible=False)
    bar.advance(task)
    bar.advance(task)
    assert stream.getvalue() == ""  # nothing before the interval...
    bar.advance(task)
    bar.advance(hidden)
    assert stream.getvalue().splitlines() == ["trial point normal mole: 3/3 (0 s)"]  # ...and one at the end
    eager = LineProgress(stream := io.StringIO(), every=0.0)
    t = eager.add_task("collect", total=2)
    eager.advance(t)
    assert stream.getvalue().startswith("collect: 1/2 (")


def test_trial_config_rerun_is_bit_identical_and_refuses_other_settings(models, tmp_path, capsys):
    first = tmp_path / "first"
    main_args = ["trial", "--env", "point", "--schedule", "aba", "--method", "mole", "--preset", "test",
                 "--steps", "40", "--seed", "3", "--mixture", "alpha=2", "--prior", str(models / "prior.safetensors"),
                 "--out", str(first)]
    with pytest.raises(SystemExit) as exit_info:
        main(main_args)
    assert exit_info.value.code == 0
    recorded = json.loads((first / "config.json").read_text())
    assert recorded["seed"] == 3 and recorded["steps"] == 40
    assert recorded["mixture"] == {**WORKING_MIXTURE, "alpha": 2.0}  # merged over the preset
    timing = {"plan_ms", "step_ms"}  # wall times, the only columns allowed to differ
    reference = pq.read_table(first / "steps.parquet").drop(list(timing))
    for source in (first / "config.json", first / "summary.json", first):
        again = tmp_path / f"again-{source.name}"
        with pytest.raises(SystemExit) as exit_info:
            main(["trial", "--config", str(source), "--out", str(again)])
        assert exit_info.value.code == 0
        assert pq.read_table(again / "steps.parquet").drop(list(timing)).equals(reference)
        assert json.loads((again / "config.json").read_text()) == recorded
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["trial", "--config", str(first), "--seed", "4", "--method", "kshot", "--out", str(tmp_path / "x")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --config takes every setting from its file; drop --method, --seed"
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit) as exit_info:
        main(["trial", "--config", str(tmp_path / "nope.json")])
    assert exit_info.value.code == 2
    assert "config file" in capsys.readouterr().err


def test_default_threads_take_every_core_when_idle_and_one_when_busy():
    from mole_cli.runtime import MAX_THREADS, default_threads

    assert default_threads(cores=2, load=0.1) == 2
    assert default_threads(cores=2, load=1.0) == 1  # one other busy process on two cores
    assert default_threads(cores=16, load=3.0) == MAX_THREADS
    assert default_threads(cores=16, load=15.0) == 1
    assert default_threads(cores=1, load=0.0) == 1


@pytest.mark.parametrize("command", [["trial", "--env", "point", "--schedule", "aba"],
                                     ["collect", "--env", "point", "--family", "switch"],
                                     ["meta-train", "--env", "point", "--family", "switch"]])
def test_bad_threads_is_a_one_line_error_before_anything_is_written(command, tmp_path, capsys):
    out = tmp_path / "out"
    for value, message in (("0", "must be a positive integer, got 0"), ("100000", "must be at most 512, got 100000")):
        with pytest.raises(SystemExit) as exit_info:
            main([*command, "--threads", value, "--out", str(out)])
        assert exit_info.value.code == 2
        assert capsys.readouterr().err.strip() == f"error: --threads {message}"
        assert not out.exists()


@pytest.mark.skipif(not Path("/proc/loadavg").exists(), reason="needs /proc/loadavg")
def test_other_running_sees_a_busy_neighbour_at_once():
    from mole_cli.runtime import other_running

    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        assert other_running() >= 1  # counted now, not a minute later as in the load average
    finally:
        spinner.kill()
        spinner.wait()

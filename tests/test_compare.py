"""`mole compare` on the analytic task: the sweep, its files, resuming after a kill, worker independence."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import pytest

from mole_cli.cli import main
from mole_cli.config import meta_train_config
from mole_cli.errors import MoleError
from mole_cli.online.methods import METHODS
from mole_cli.report import plots
from mole_cli.report.tables import segment_columns
from mole_cli.stages.compare import run_compare, split_schedules
from mole_cli.stages.metatrain import meta_train

STEPS = 120  # aba switches at 100: two segments per trial
SWEEP = dict(env="point", schedules="normal,aba", methods=",".join(METHODS), seeds=2, steps=STEPS, preset="test")
N_TRIALS = 2 * len(METHODS) * 2


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    out = tmp_path_factory.mktemp("models") / "point"
    meta_train(meta_train_config("point", "switch", "test", iterations=2, epochs=3, steps_per_iteration=96,
                                 tasks_per_iteration=3), out)
    return out / "prior.safetensors", out / "mbrl.safetensors"


@pytest.fixture(scope="module")
def sweep(models, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    df = run_compare(**SWEEP, workers=2, threads=1, out=out, prior=models[0], plain=models[1])
    return out, df


def _cli_args(models, out, workers):
    return [sys.executable, "-m", "mole_cli.cli", "compare", "--env", "point", "--schedules", SWEEP["schedules"],
            "--methods", SWEEP["methods"], "--seeds", "2", "--steps", str(STEPS), "--preset", "test",
            "--prior", str(models[0]), "--plain", str(models[1]), "--workers", str(workers), "--out", str(out)]


def _resaved(prior, path, **training):
    """The prior's weights saved at ``path`` with other training settings."""
    from mole_cli.io.checkpoint import load_model, save_model, user_metadata

    params, model, meta = load_model(prior)
    tc = json.loads(meta["training_config"]) | training
    save_model(path, params, model, {**user_metadata(meta), "training_config": json.dumps(tc)})
    return path


def _finished(out):
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "trials").glob("*/summary.json")}


def _comparable(df):
    return df.drop(columns=["wall_s"]).sort_values(["schedule", "method", "seed"]).reset_index(drop=True)


def test_sweep_writes_one_row_per_trial_readable_everywhere(sweep):
    out, df = sweep
    assert len(df) == N_TRIALS
    for reader in (lambda p: pq.read_table(p).to_pandas(), pd.read_parquet, lambda p: pl.read_parquet(p).to_pandas()):
        table = reader(out / "results.parquet")
        assert len(table) == N_TRIALS
        assert {"env", "schedule", "method", "seed", "return", "segment_returns", "n_components"} <= set(table.columns)
    assert set(df["method"]) == set(METHODS) and set(df["schedule"]) == {"normal", "aba"}
    assert sorted(df.groupby(["schedule", "method"]).size().unique()) == [2]
    for row in df.to_dict("records"):  # every row is its trial's summary
        summary = json.loads((out / row["run_dir"] / "summary.json").read_text())
        assert row["return"] == pytest.approx(summary["return"])
        assert list(row["segment_returns"]) == pytest.approx(summary["segment_returns"])
    aba = df[df["schedule"] == "aba"]
    assert all(list(ts[:2]) == ["normal", "reversed"] for ts in aba["segment_tasks"])
    assert (df.loc[df["method"] != "mole", "n_components"] == 1).all()
    assert (df["upright"] == 1.0).all() and (df["first_flip"] == -1).all()  # the point mass cannot fall over
    for row in df.to_dict("records"):  # final_x is the trial's last forward position
        x = pq.read_table(out / row["run_dir"] / "steps.parquet", columns=["x"]).column("x").to_pylist()
        assert row["final_x"] == x[-1]


def test_results_carry_settings_columns_and_the_sweep_as_metadata(sweep):
    out, df = sweep
    table = pq.read_table(out / "results.parquet")
    meta = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
    from mole_cli import __version__

    assert meta["mole.version"] == __version__ and meta["mole.schema_version"] == "1"
    recorded = json.loads(meta["mole.compare"])
    assert recorded == json.loads((out / "compare.json").read_text())
    assert recorded["schedules"] == SWEEP["schedules"] and recorded["seeds"] == 2
    for row in df.to_dict("records"):
        cfg = json.loads(row["config"])
        assert cfg == json.loads((out / row["run_dir"] / "config.json").read_text())
        for column in ("preset", "planner", "horizon", "precision", "score", "k", "online_steps", "adapt"):
            assert row[column] == cfg[column], column
        assert row["lr"] == pytest.approx(cfg["lr"]) and json.loads(row["mixture"]) == cfg["mixture"]


def test_compare_config_reruns_the_sweep_into_another_folder(sweep, models, tmp_path, capsys):
    from mole_cli.cli import main

    out, df = sweep
    again = tmp_path / "again"
    with pytest.raises(SystemExit) as exit_info:
        main(["compare", "--config", str(out / "compare.json"), "--out", str(again), "--workers", "2"])
    assert exit_info.value.code == 0
    rerun = pd.read_parquet(again / "results.parquet")
    assert len(rerun) == N_TRIALS
    pd.testing.assert_frame_equal(_comparable(rerun).drop(columns=["run_dir"]),
                                  _comparable(df).drop(columns=["run_dir"]))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["compare", "--config", str(out), "--seeds", "5"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip() == "error: --config takes every setting from its file; drop --seeds"


def test_ray_executor_gives_the_pools_results_and_resumes(sweep, models, tmp_path, capsys):
    pytest.importorskip("ray")
    out, df = sweep
    small = dict(SWEEP, schedules="aba", seeds=1)
    on_ray = run_compare(**small, workers=2, threads=1, out=tmp_path / "ray", prior=models[0], plain=models[1],
                         executor="ray")
    expected = df[(df["schedule"] == "aba") & (df["seed"] == 0)]
    assert len(on_ray) == len(METHODS)
    pd.testing.assert_frame_equal(_comparable(on_ray).drop(columns=["run_dir"]),
                                  _comparable(expected).drop(columns=["run_dir"]))
    again = run_compare(**small, workers=2, threads=1, out=tmp_path / "ray", prior=models[0], plain=models[1],
                        executor="ray")  # resumes: everything is finished
    assert f"{len(METHODS)} already finished, 0 run" in capsys.readouterr().out
    assert len(again) == len(METHODS)


def test_compare_json_prints_one_object_with_every_trial(sweep, models, capsys):
    from mole_cli.cli import main

    out, df = sweep
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["compare", "--config", str(out), "--json"])  # everything finished: nothing runs
    assert exit_info.value.code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["out"] == str(out) and len(printed["results"]) == N_TRIALS
    by_run = {r["run_dir"]: r for r in printed["results"]}
    for row in df.to_dict("records"):
        assert by_run[row["run_dir"]]["return"] == pytest.approx(row["return"])
        assert by_run[row["run_dir"]]["segment_returns"] == pytest.approx(list(row["segment_returns"]))


def test_summary_md_has_per_method_and_per_segment_returns(sweep):
    out, df = sweep
    text = (out / "summary.md").read_text()
    assert "## point / aba" in text and "## point / normal" in text
    assert "seg 0: normal" in text and "seg 1: reversed" in text
    assert "seg 2" not in text  # the third segment starts after STEPS: not reached, not shown
    assert "| first flip (median step) | final x (m) |" in text and "| never |" in text
    aba = text.split("## point / aba")[1]
    mole = df[(df["schedule"] == "aba") & (df["method"] == "mole")]["return"]
    expected = f"{mole.mean():.1f} ± {mole.std(ddof=1):.1f}"
    assert any(line.startswith("| mole | 2 | " + expected) for line in aba.splitlines())
    for method in METHODS:
        assert f"| {method} | 2 |" in aba


def test_figures_hold_every_method(sweep):
    out, df = sweep
    for name in ("returns.png", "cumulative.png"):
        assert (out / "figures" / name).stat().st_size > 10_000
    bars = plots.returns_figure(df).artists["bars"]
    assert len(bars) == 2 * len(METHODS)  # one bar per schedule x method
    curves = plots.trial_curves(sorted(p.parent for p in (out / "trials").glob("*/summary.json")))
    assert len(plots.cumulative_figure(curves).artists["lines"]) == 2 * len(METHODS)


def test_rerun_skips_every_finished_trial(sweep, models, capsys):
    out, df = sweep
    before = _finished(out)
    again = run_compare(**SWEEP, workers=2, threads=1, out=out, prior=models[0], plain=models[1])
    assert f"{N_TRIALS} already finished, 0 run" in capsys.readouterr().out
    assert _finished(out) == before  # no summary rewritten
    pd.testing.assert_frame_equal(_comparable(again), _comparable(df))


def test_a_sweep_of_fewer_methods_with_the_same_models_reuses_their_trials(sweep, models, tmp_path, capsys):
    """The appendix's shipped-prior run reuses the main sweep's MOLe trials: both name the same
    models, so a MOLe-only sweep records the plain model it was given and matches them."""
    out = tmp_path / "copy"
    shutil.copytree(sweep[0], out)
    one = dict(SWEEP, methods="mole")
    run_compare(**one, workers=1, threads=1, out=out, prior=models[0], plain=models[1])
    assert f"{2 * 2} already finished, 0 run" in capsys.readouterr().out
    run_compare(**one, workers=1, threads=1, out=out, prior=models[0])  # MOLe never loads the plain model
    assert f"{2 * 2} already finished, 0 run" in capsys.readouterr().out
    recorded = (out / "compare.json").read_bytes()
    other = _resaved(models[0], tmp_path / "other.safetensors", inner_lr=0.05)
    with pytest.raises(MoleError, match="other settings"):  # another prior for MOLe: another trial
        run_compare(**one, workers=1, threads=1, out=out, prior=other, plain=models[1])
    assert (out / "compare.json").read_bytes() == recorded  # refused before anything was written


def test_a_sweep_finds_its_trials_after_the_model_files_moved(sweep, models, tmp_path, capsys):
    """Another checkout or worktree: the same files elsewhere are the same trials (by the recorded
    digest); a different file at the new place is not."""
    out = tmp_path / "moved"
    shutil.copytree(sweep[0], out)
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    for path in models:
        shutil.copy(path, moved / path.name)
    prior, plain = moved / models[0].name, moved / models[1].name
    two = dict(SWEEP, methods="kshot,mbrl")
    run_compare(**two, workers=1, threads=1, out=out, prior=prior, plain=plain)
    assert f"{2 * 2 * 2} already finished, 0 run" in capsys.readouterr().out
    _resaved(models[0], prior, inner_lr=0.05)
    with pytest.raises(MoleError, match="other settings"):
        run_compare(**two, workers=1, threads=1, out=out, prior=prior, plain=plain)


def test_a_trial_recorded_before_a_setting_existed_counts_at_its_default(sweep, models, tmp_path, capsys):
    """A sweep resumed after an upgrade: a finished trial's record lacks a setting added since
    (it ran at that setting's default) and still counts as finished; a record of another value
    of the setting does not."""
    out = tmp_path / "older"
    shutil.copytree(sweep[0], out)
    one = dict(SWEEP, methods="continued", schedules="aba", seeds=1)
    path = out / "trials" / "point-aba-continued-s0" / "summary.json"
    summary = json.loads(path.read_text())
    config = json.loads(summary["config"])
    assert config.pop("max_grad_norm") is None  # the test preset's default on the point task
    path.write_text(json.dumps({**summary, "config": json.dumps(config, sort_keys=True)}))
    run_compare(**one, workers=1, threads=1, out=out, prior=models[0], plain=models[1])
    assert "1 already finished, 0 run" in capsys.readouterr().out
    path.write_text(json.dumps({**summary, "config": json.dumps({**config, "max_grad_norm": 1.0}, sort_keys=True)}))
    with pytest.raises(MoleError, match="other settings"):
        run_compare(**one, workers=1, threads=1, out=out, prior=models[0], plain=models[1])


def test_killed_sweep_reruns_only_the_unfinished_trials(sweep, models, tmp_path, capsys):
    out = tmp_path / "killed"
    env = {**os.environ, "MOLE_QUIET": "1"}
    child = subprocess.Popen(_cli_args(models, out, workers=1), env=env, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    try:
        while len(_finished(out)) < 3:
            assert child.poll() is None, child.stderr.read().decode()
            assert time.monotonic() < deadline, "sweep made no progress"
            time.sleep(0.05)
    finally:
        os.killpg(child.pid, signal.SIGKILL)  # the whole sweep: its CLI process and its worker
        child.wait()
    survived = _finished(out)
    assert 3 <= len(survived) < N_TRIALS
    # A half-written trial directory is redone, not trusted: plant one beside the kill's own.
    unfinished = sorted({p.name for p in (out / "trials").iterdir()} - set(survived))
    planted = out / "trials" / "point-aba-mbrl-s1"
    if planted.name not in survived:
        planted.mkdir(parents=True, exist_ok=True)
        (planted / "run.mcap").write_bytes(b"not an mcap file")
    resumed = run_compare(**SWEEP, workers=2, threads=1, out=out, prior=models[0], plain=models[1])
    printed = capsys.readouterr().out
    assert f"{len(survived)} already finished, {N_TRIALS - len(survived)} run" in printed
    after = _finished(out)
    assert len(after) == N_TRIALS
    assert {name: after[name] for name in survived} == survived  # finished trials untouched
    for name in unfinished:
        assert name in after
    assert (planted / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"
    # Killed, resumed and spread over 1 then 2 workers: the same numbers as the uninterrupted sweep.
    pd.testing.assert_frame_equal(_comparable(resumed).drop(columns=["run_dir"]),
                                  _comparable(sweep[1]).drop(columns=["run_dir"]))


def test_steps_tables_do_not_depend_on_workers(sweep, models, tmp_path):
    out = tmp_path / "one-worker"
    run_compare(**{**SWEEP, "methods": "mole,mbrl-online", "schedules": "aba"}, workers=1, threads=1, out=out,
                prior=models[0], plain=models[1])
    for run in sorted((out / "trials").iterdir()):
        a = pq.read_table(run / "steps.parquet")
        b = pq.read_table(sweep[0] / "trials" / run.name / "steps.parquet")
        cols = [c for c in a.column_names if c not in ("step_ms", "plan_ms")]
        assert a.select(cols).equals(b.select(cols)), run.name


def test_a_finished_trial_with_other_settings_is_refused_not_overwritten(sweep, models, tmp_path):
    out = tmp_path / "other"
    small = {**SWEEP, "methods": "mbrl", "schedules": "normal", "seeds": 1}
    run_compare(**small, workers=1, threads=1, out=out, prior=models[0], plain=models[1])
    before = _finished(out)
    with pytest.raises(MoleError, match=rf"other settings \(steps: {STEPS} recorded, {STEPS + 10} now\)"):
        run_compare(**{**small, "steps": STEPS + 10}, workers=1, threads=1, out=out, prior=models[0],
                    plain=models[1])
    assert _finished(out) == before


@pytest.mark.parametrize("args, fragment", [
    (["--methods", "mole,zzz"], "valid choices"),
    (["--methods", "mole,mole"], "twice"),
    (["--schedules", "normal,zzz"], "valid choices"),
    (["--schedules", "normal,normal"], "twice"),
    (["--seeds", "0"], "positive"),
    (["--mixture", "em_iters=2"], "--mixture does not apply to method mbrl (it never adapts); drop it"),
    (["--methods", "kshot,mbrl-online", "--mixture", "em_iters=2", "--online-optimizer", "adam"],
     "--mixture does not apply to any of the methods kshot, mbrl-online (their online options: --lr"),
    (["--seeds", "100000000000000000000"], "makes 100,000,000,000,000,000,000 trials"),
    (["--workers", "0"], "positive"),
    (["--steps", "-3"], "positive"),
    (["--precision", "fp8"], "valid choices"),
    (["--schedules", ""], "--schedules needs a list"),
    (["--ray-address", "127.0.0.1:1"], "--ray-address only applies to --executor ray"),
    (["--executor", "ray", "--ray-address", "127.0.0.1:1"], "cannot reach a Ray cluster at '127.0.0.1:1'"),
    (["--executor", "ray", "--ray-address", "headnode"], "--ray-address must be auto or HOST:PORT"),
    (["--threads", "100000"], "at most 512"),
])
def test_bad_compare_inputs_are_one_line_errors(args, fragment, models, tmp_path, capsys):
    base = {"--schedules": "normal", "--methods": "mbrl", "--seeds": "1", "--steps": "10"}
    for flag, value in zip(args[::2], args[1::2]):
        base[flag] = value
    argv = ["compare", "--env", "point", "--preset", "test", "--prior", str(models[0]), "--plain",
            str(models[1]), "--out", str(tmp_path / "bad")] + [x for kv in base.items() for x in kv]
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and fragment in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_schedule_lists_and_segment_columns():
    assert split_schedules("a,b") == ["a", "b"]
    assert split_schedules("normal:10,reversed:10;aba") == ["normal:10,reversed:10", "aba"]
    with pytest.raises(MoleError):
        split_schedules("a,,b")
    few = segment_columns(["normal", "reversed", "normal"])
    assert [i for _, i in few] == [0, 1, 2]
    many = segment_columns(["normal", "sign-negative"] * 4)
    assert many == [("normal first (seg 0)", 0), ("normal last (seg 6)", 6),
                    ("sign-negative first (seg 1)", 1), ("sign-negative last (seg 7)", 7)]


def test_data_amount_counts_iteration_zeros_random_data():
    from mole_cli.report.data_amount import transitions_trained_on

    assert transitions_trained_on({"steps_per_iteration": 2400, "random_steps": None}, 3) == 4 * 2400
    assert transitions_trained_on({"steps_per_iteration": 2400, "random_steps": 86_400}, 0) == 86_400
    assert transitions_trained_on({"steps_per_iteration": 2400, "random_steps": 86_400}, 3) == 86_400 + 3 * 2400


def test_data_amount_figure_reads_each_trials_prior_iteration(models, tmp_path, capsys):
    from mole_cli.report.data_amount import data_amount_figure, data_amount_points

    checkpoints = models[0].parent / "checkpoints"
    results = []
    for it in (0, 1):
        out = tmp_path / f"iter{it}"
        run_compare(env="point", schedules="aba", methods="mole,kshot", seeds=2, steps=40, preset="test",
                    workers=1, threads=1, out=out, prior=checkpoints / f"iter{it:02d}-prior.safetensors",
                    plain=models[1])
        results.append(out / "results.parquet")
    points = data_amount_points(results)
    assert sorted(set(points["transitions"])) == [96, 192]  # (iteration + 1) x steps_per_iteration
    assert sorted(set(points["iteration"])) == [0, 1] and len(points) == 2 * 2 * 2
    lines = data_amount_figure(points).artists["lines"]
    assert sorted(line.get_gid() for line in lines) == ["aba|kshot", "aba|mole"]
    for line in lines:
        method = line.get_gid().split("|")[1]
        expected = points[points["method"] == method].groupby("transitions")["ret"].mean().to_numpy()
        assert list(line.get_xdata()) == [96, 192]
        assert list(line.get_ydata()) == pytest.approx(list(expected))
    png = tmp_path / "amount.png"
    with pytest.raises(SystemExit) as ok:
        main(["plot", "data-amount", *map(str, results), "--out", str(png)])
    assert ok.value.code == 0 and png.stat().st_size > 10_000
    capsys.readouterr()
    with pytest.raises(SystemExit) as bad:
        main(["plot", "data-amount", str(tmp_path / "nope.parquet"), "--out", str(png)])
    err = capsys.readouterr().err
    assert bad.value.code == 2 and "nope.parquet" in err and len(err.strip().splitlines()) == 1
    figure = png.read_bytes()
    with pytest.raises(SystemExit) as twice:  # the same trials twice would weigh double in every mean
        main(["plot", "data-amount", str(results[0]), str(results[1]), str(results[1].parent / "." / "results.parquet"),
              "--out", str(png), "--force"])
    err = capsys.readouterr().err
    assert twice.value.code == 2 and "given twice" in err and len(err.strip().splitlines()) == 1
    assert png.read_bytes() == figure


def test_first_flip_cell_says_how_many_seeds_flipped():
    from mole_cli.report.tables import first_flip_cell as _first_flip

    assert _first_flip(pd.Series([-1, -1])) == "never"
    assert _first_flip(pd.Series([40, 60, 100])) == "60"
    assert _first_flip(pd.Series([40, -1, 100])) == "70 (2 of 3 flipped)"


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _group_members(pgid: int) -> list[str]:
    out = subprocess.run(["ps", "-o", "pid,args", "-g", str(pgid)], capture_output=True, text=True).stdout
    return out.splitlines()[1:]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_cancels_queued_trials_and_exits_130_in_one_line(models, tmp_path, signum):
    from mcap.reader import make_reader

    out = tmp_path / "interrupted"
    args = [sys.executable, "-m", "mole_cli", "compare", "--env", "point", "--schedules", "normal",
            "--methods", "mbrl,continued", "--seeds", "3", "--steps", "200000", "--preset", "test",
            "--prior", str(models[0]), "--plain", str(models[1]), "--workers", "2", "--out", str(out)]
    env = {**os.environ, "MOLE_QUIET": "1"}
    # SIGINT as a terminal would have it, even where this test runs with it ignored (nohup, CI).
    child = subprocess.Popen(args, env=env, start_new_session=True, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        running = []
        while len(running) < 2:
            assert child.poll() is None, child.stderr.read()
            assert time.monotonic() < deadline, "no trial started"
            running = ([p for p in (out / "trials").glob("*/run.mcap") if p.stat().st_size > 1000]
                       if out.exists() else [])
            time.sleep(0.2)
        t0 = time.monotonic()
        child.send_signal(signum)  # to the sweep's own process only: it must pass it on
        _, err = child.communicate(timeout=60)
        # No worker outlives the sweep: its session empties (the pool's resource tracker may
        # take a moment to notice that its pipe closed).
        gone = time.monotonic() + 10
        while _group_alive(child.pid):
            assert time.monotonic() < gone, f"processes outlived the sweep: {_group_members(child.pid)}"
            time.sleep(0.2)
    finally:  # whatever happened, leave no process of the sweep's session behind
        with contextlib.suppress(ProcessLookupError):
            os.killpg(child.pid, signal.SIGKILL)
        child.wait()
    assert child.returncode == 130
    assert time.monotonic() - t0 < 2 + 5  # the next flush (at most 2 s away) plus 5 s
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "rerun the same command" in lines[0]
    started = sorted(p.parent.name for p in (out / "trials").glob("*/run.mcap"))
    assert len(started) == 2  # the four queued trials never started
    for path in (out / "trials").glob("*/run.mcap"):
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()  # whole: the summary section was written
        assert summary is not None and summary.statistics.message_count > 0


def test_a_gradient_clip_is_recorded_and_changes_the_adapting_methods_only(models, sweep, tmp_path):
    """--max-grad-norm reaches every online step: a clip far below the usual gradient norm changes
    what continued plans with (so its trajectory), not the fixed plain model's."""
    out = tmp_path / "clipped"
    df = run_compare(env="point", schedules="aba", methods="continued,mbrl", seeds=1, steps=STEPS, preset="test",
                     workers=1, threads=1, out=out, prior=models[0], plain=models[1],
                     settings={"max_grad_norm": 1e-4})
    assert (df["max_grad_norm"] == 1e-4).all()
    assert all(json.loads(c)["max_grad_norm"] == 1e-4 for c in df["config"])
    free = sweep[1]
    free = free[(free["schedule"] == "aba") & (free["seed"] == 0)].set_index("method")["return"]
    clipped = df.set_index("method")["return"]
    assert clipped["mbrl"] == pytest.approx(free["mbrl"])  # nothing to clip
    assert clipped["continued"] != pytest.approx(free["continued"])


def test_an_online_optimizer_is_recorded_and_changes_the_adapting_methods_only(models, sweep, tmp_path):
    """--online-optimizer reaches continued's steps (so its trajectory) and is a results column;
    the fixed plain model plans as before."""
    df = run_compare(env="point", schedules="aba", methods="continued,mbrl", seeds=1, steps=STEPS, preset="test",
                     workers=1, threads=1, out=tmp_path / "adam", prior=models[0], plain=models[1],
                     settings={"online_optimizer": "adam:0.01"})
    assert (df["online_optimizer"] == "adam:0.01").all()
    assert all(json.loads(c)["online_optimizer"] == "adam:0.01" for c in df["config"])
    free = sweep[1]
    free = free[(free["schedule"] == "aba") & (free["seed"] == 0)].set_index("method")["return"]
    adam = df.set_index("method")["return"]
    assert adam["mbrl"] == pytest.approx(free["mbrl"])
    assert adam["continued"] != pytest.approx(free["continued"])


def test_an_online_anchor_is_recorded_and_changes_the_carried_forward_methods_only(models, sweep, tmp_path):
    """--online-anchor reaches continued's steps and MOLe's M step and is a results column; k-shot,
    which steps from the prior every time anyway, plans as before."""
    df = run_compare(env="point", schedules="aba", methods="continued,kshot,mole", seeds=1, steps=STEPS,
                     preset="test", workers=1, threads=1, out=tmp_path / "anchored", prior=models[0], plain=models[1],
                     settings={"online_anchor": 0.5})
    assert (df["online_anchor"] == 0.5).all()
    assert all(json.loads(c)["online_anchor"] == 0.5 for c in df["config"])
    free = sweep[1]
    free = free[(free["schedule"] == "aba") & (free["seed"] == 0)].set_index("method")["return"]
    anchored = df.set_index("method")["return"]
    assert anchored["kshot"] == pytest.approx(free["kshot"])
    assert anchored["continued"] != pytest.approx(free["continued"])
    assert anchored["mole"] != pytest.approx(free["mole"])

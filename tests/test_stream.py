"""mole stream: tables in, prequential runs out with the trial artefact contract."""

import json

import numpy as np
import pandas as pd
import pytest
import torch
from typer.testing import CliRunner

from mole_cli.cli import app, main
from mole_cli.stream.generate import meta_train_table, stream, write_table
from mole_cli.stream.run import run_stream
from mole_cli.stream.table import read_table
from mole_cli.stream.train import (
    StreamTrainConfig,
    load_stream_model,
    meta_train_stream,
    save_stream_models,
)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    write_table(meta_train_table("point", 12, 80, seed=3), d / "train.parquet")
    table = read_table(d / "train.parquet", "y", task_column="regime")
    res = meta_train_stream(table, StreamTrainConfig(k=8, m=8, rounds=2, epochs_per_round=2, steps_per_epoch=10))
    prior, plain = save_stream_models(res, d / "models")
    write_table(stream("point", 120, seed=0), d / "test.parquet")
    return d, prior, plain, res


def test_prediction_comes_before_learning(models, tmp_path):
    d, prior, plain, res = models
    table = read_table(d / "test.parquet", "y", task_column="regime")
    params, model, _ = load_stream_model(prior)
    run_stream(table, "continued", prior, plain, tmp_path / "c")
    steps = pd.read_parquet(tmp_path / "c" / "steps.parquet")
    with torch.no_grad():
        first = model.predict(params, torch.as_tensor(table.x[:8]))[:, 0].numpy()
    # The first update happens after example 7 is predicted: examples 0-7 see the prior alone.
    np.testing.assert_allclose(steps["predicted_return"].to_numpy()[:8], first, rtol=1e-5)
    with torch.no_grad():
        ninth = float(model.predict(params, torch.as_tensor(table.x[8:9]))[0, 0])
    assert abs(steps["predicted_return"].iloc[8] - ninth) > 1e-6  # example 8 is predicted by the adapted model
    err = (steps["predicted_return"] - steps["x"]) ** 2
    np.testing.assert_allclose(-steps["reward"], err, rtol=1e-4)


def test_k_sets_the_window_and_is_recorded(models, tmp_path):
    d, prior, plain, _ = models
    out = tmp_path / "k4"
    result = CliRunner().invoke(app, ["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior),
                                      "--target", "y", "--task-column", "regime", "--method", "continued", "--k", "4",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads(json.loads((out / "summary.json").read_text())["config"])["k"] == 4
    params, model, _ = load_stream_model(prior)
    table = read_table(d / "test.parquet", "y", task_column="regime")
    pred = pd.read_parquet(out / "steps.parquet")["predicted_return"].to_numpy()
    with torch.no_grad():
        unadapted = model.predict(params, torch.as_tensor(table.x[:5]))[:, 0].numpy()
    # With K = 4 the first update follows example 3 (the model's K = 8 would wait for example 7).
    np.testing.assert_allclose(pred[:4], unadapted[:4], rtol=1e-5)
    assert abs(pred[4] - unadapted[4]) > 1e-6


def test_a_gradient_clip_is_recorded_and_bounds_the_online_step(models, tmp_path):
    d, prior, plain, _ = models
    preds = {}
    for clip in (None, 1e-6):
        out = tmp_path / f"clip{clip}"
        args = ["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior), "--target", "y",
                "--task-column", "regime", "--method", "continued", "--out", str(out)]
        result = CliRunner().invoke(app, args + ([] if clip is None else ["--max-grad-norm", str(clip)]))
        assert result.exit_code == 0, result.output
        assert json.loads(json.loads((out / "summary.json").read_text())["config"])["max_grad_norm"] == clip
        preds[clip] = pd.read_parquet(out / "steps.parquet")["predicted_return"].to_numpy()
    params, model, _ = load_stream_model(prior)
    table = read_table(d / "test.parquet", "y", task_column="regime")
    with torch.no_grad():
        unadapted = model.predict(params, torch.as_tensor(table.x))[:, 0].numpy()
    # A clip of 1e-6 leaves the steps too short to move a prediction; without one they do.
    np.testing.assert_allclose(preds[1e-6], unadapted, rtol=1e-4, atol=1e-5)
    assert np.abs(preds[None] - unadapted).max() > 1e-3


def test_a_stream_run_keeps_the_trial_contract(models, tmp_path):
    d, prior, plain, _ = models
    table = read_table(d / "test.parquet", "y", task_column="regime")
    s = run_stream(table, "mole", prior, plain, tmp_path / "m", mixture={"sigma2": 0.1})
    trial_columns = ['t', 'task', 'segment', 'obs', 'action', 'reward', 'cum_reward', 'x', 'posterior', 'active',
                     'n_components', 'created', 'predicted_return', 'plan_ms', 'pred_mse', 'step_ms', 'events']
    assert list(pd.read_parquet(tmp_path / "m" / "steps.parquet").columns) == trial_columns
    assert s["steps"] == 120 and s["rmse"] > 0 and 0 < s["matching_accuracy"] <= 1
    assert json.loads((tmp_path / "m" / "summary.json").read_text())["method"] == "mole"
    result = CliRunner().invoke(app, ["info", str(tmp_path / "m" / "run.mcap")])
    assert result.exit_code == 0, result.output


def test_selection_picks_the_best_round(models):
    *_, res = models
    posts = [r["val_post"] for r in res["rounds"]]
    assert res["selected_round"] == 1 + int(np.argmin(posts))


def _exit(args, capsys):
    with pytest.raises(SystemExit) as info:
        main(args)
    return info.value.code, capsys.readouterr().err


@pytest.mark.parametrize("make, fragment", [
    (lambda p: pd.DataFrame({"a": [1.0], "b": [2.0]}).to_parquet(p), "no target column 'y'"),
    (lambda p: pd.DataFrame({"a": ["x"], "y": [2.0]}).to_parquet(p), "not numeric"),
    (lambda p: pd.DataFrame({"a": [1.0, float("nan")], "y": [2.0, 3.0]}).to_parquet(p), "column 'a' has 1 missing"),
    (lambda p: p.write_bytes(b""), "is empty"),
])
def test_bad_tables_are_one_line_errors(make, fragment, tmp_path, models, capsys):
    d, prior, *_ = models
    bad = tmp_path / "bad.parquet"
    make(bad)
    code, err = _exit(["stream", "run", "--data", str(bad), "--prior", str(prior), "--target", "y",
                       "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_unknown_format_and_method_are_refused(tmp_path, models, capsys):
    d, prior, *_ = models
    (tmp_path / "t.json").write_text("{}")
    code, err = _exit(["stream", "run", "--data", str(tmp_path / "t.json"), "--prior", str(prior), "--target", "y"],
                      capsys)
    assert code == 2 and "valid choices: .parquet, .csv" in err
    code, err = _exit(["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior), "--target", "y",
                       "--method", "oracle"], capsys)
    assert code == 2 and "valid choices: mole" in err


def test_bad_stream_requests_are_one_line_errors_before_anything_is_written(tmp_path, models, capsys):
    d, prior, plain, _ = models
    test = str(d / "test.parquet")
    blocker = tmp_path / "a-file"
    blocker.write_text("keep")
    other = tmp_path / "other.parquet"
    pd.read_parquet(test).rename(columns={"x0": "z0"}).to_parquet(other)
    one_task = tmp_path / "one.parquet"
    pd.read_parquet(d / "train.parquet").assign(regime="A").to_parquet(one_task)
    out = tmp_path / "o"
    run = ["stream", "run", "--data", test, "--target", "y", "--task-column", "regime"]
    cmp = ["stream", "compare", test, "--prior", str(prior), "--plain", str(plain), "--target", "y", "--peers", "",
           "--task-column", "regime"]
    cases = [
        (run + ["--prior", str(plain), "--out", str(out)], "is the plain model; give the MAML prior (--prior)"),
        (run + ["--prior", str(prior), "--out", str(blocker)], "is a file; give a directory path"),
        (run + ["--prior", str(prior), "--features", "x0,y", "--out", str(out)], "names the target column 'y'"),
        (run + ["--prior", str(prior), "--features", "x0,x0", "--out", str(out)], "names x0 more than once"),
        (cmp + ["--methods", "", "--out", str(out)], "nothing to compare"),
        (cmp + ["--methods", "mole,mole", "--out", str(out)], "--methods names mole more than once"),
        (cmp + [str(other), "--methods", "continued", "--out", str(out)], "the stream 'other' has"),
        (cmp + ["--out", str(blocker)], "is a file; give a directory path"),
        (["stream", "meta-train", "--data", str(one_task), "--target", "y", "--task-column", "regime",
          "--out", str(out)], "needs at least two tasks"),
        (["stream", "meta-train", "--data", str(d / "train.parquet"), "--target", "y", "--task-column", "regime",
          "--rounds", "0", "--out", str(out)], "--rounds must be >= 1, got 0"),
        (["stream", "generate", "--drift", "gradual", "--width", "0", "--out", str(out)], "--width must be >= 1"),
        (["stream", "run", "--data", test, "--target", "y", "--prior", str(prior), "--out", str(out)],
         "pass --task-column regime"),
        (run + ["--prior", str(prior), "--method", "plain", "--plain", str(plain), "--mixture", "em_iters=2",
                "--out", str(out)], "--mixture does not apply to method plain (it never adapts); drop it"),
        (run + ["--prior", str(prior), "--method", "kshot", "--online-anchor", "0.5", "--out", str(out)],
         "--online-anchor does not apply to method kshot"),
    ]
    for args, fragment in cases:
        code, err = _exit(args, capsys)
        assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1, (args, err)
        assert not out.exists(), args
    assert blocker.read_text() == "keep"


def test_compare_sets_methods_beside_a_river_peer(models, tmp_path):
    pytest.importorskip("river")
    from mole_cli.stream.compare import compare_streams, summary_table

    d, prior, plain, _ = models
    table = read_table(d / "test.parquet", "y", task_column="regime")
    df = compare_streams([("s0", table), ("s1", table)], prior, plain, tmp_path / "c", ["mole", "continued"], ["hat"])
    assert set(df["method"]) == {"mole", "continued", "river-hat"} and len(df) == 6
    text = summary_table(df)
    assert "| river-hat | 2 |" in text and "(paired, n = 2)" in text
    assert (tmp_path / "c" / "rolling-s0.png").stat().st_size > 1000
    again = compare_streams([("s0", table), ("s1", table)], prior, plain, tmp_path / "c2", ["continued"], ["hat"])
    assert again[again.method == "river-hat"]["rmse"].tolist() == df[df.method == "river-hat"]["rmse"].tolist()


def test_gradual_drift_mixes_regimes_only_around_the_switches():
    abrupt = stream("friedman", 2000, seed=1)["regime"]
    gradual = stream("friedman", 2000, seed=1, drift="gradual", width=100)["regime"]
    assert (abrupt[:500] == "A").all() and (abrupt[500:1000] == "B").all()
    differ = np.flatnonzero(abrupt != gradual)
    assert len(differ) > 10 and all(any(abs(i - s) <= 50 for s in (500, 1000, 1500)) for i in differ)
    near = gradual[450:550]
    assert (near[:10] == "A").mean() > 0.7 and (near[-10:] == "B").mean() > 0.7


def test_a_detector_alarm_is_recorded_in_the_runs_events_near_a_switch(models, tmp_path):
    d, prior, plain, _ = models
    table = read_table(d / "test.parquet", "y", task_column="regime")
    run_stream(table, "mole", prior, plain, tmp_path / "m", mixture={"detector": "cusum", "cusum_threshold": 5.0})
    steps = pd.read_parquet(tmp_path / "m" / "steps.parquet")
    alarms = [t for t, ev in zip(steps["t"], steps["events"]) if any("change detected" in e for e in ev)]
    switches = [t for t in range(1, len(steps)) if steps["task"].iloc[t] != steps["task"].iloc[t - 1]]
    assert alarms and switches
    assert any(0 <= a - s <= 20 for a in alarms for s in switches)  # found within 20 examples of a switch
    assert json.loads(json.loads((tmp_path / "m" / "summary.json").read_text())["config"])["mixture"]["detector"] == "cusum"


def test_an_online_optimizer_is_recorded_and_changes_continued_steps(models, tmp_path):
    d, prior, plain, _ = models
    preds = {}
    for opt in ("sgd", "adam:0.01"):
        out = tmp_path / opt.replace(":", "-")
        result = CliRunner().invoke(app, ["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior),
                                          "--target", "y", "--task-column", "regime", "--method", "continued",
                                          "--online-optimizer", opt,
                                          "--out", str(out)])
        assert result.exit_code == 0, result.output
        assert json.loads(json.loads((out / "summary.json").read_text())["config"])["online_optimizer"] == opt
        preds[opt] = pd.read_parquet(out / "steps.parquet")["predicted_return"].to_numpy()
    np.testing.assert_allclose(preds["sgd"][:8], preds["adam:0.01"][:8], rtol=1e-6)  # before the first update
    assert np.abs(preds["sgd"][8:] - preds["adam:0.01"][8:]).max() > 1e-4
    result = CliRunner().invoke(app, ["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior),
                                      "--target", "y", "--task-column", "regime", "--online-optimizer", "adagrad",
                                      "--out", str(tmp_path / "bad")])
    assert result.exit_code != 0 and "valid choices: sgd, adam" in str(result.exception)
    assert not (tmp_path / "bad").exists()


def test_an_online_anchor_is_recorded_and_changes_continued_steps(models, tmp_path):
    d, prior, plain, _ = models
    preds = {}
    for anchor in ("0", "0.5"):
        out = tmp_path / anchor
        result = CliRunner().invoke(app, ["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior),
                                          "--target", "y", "--task-column", "regime", "--method", "continued",
                                          "--online-anchor", anchor, "--out", str(out)])
        assert result.exit_code == 0, result.output
        assert json.loads(json.loads((out / "summary.json").read_text())["config"])["online_anchor"] == float(anchor)
        preds[anchor] = pd.read_parquet(out / "steps.parquet")["predicted_return"].to_numpy()
    np.testing.assert_allclose(preds["0"][:9], preds["0.5"][:9], rtol=1e-6)  # the first step starts at θ* either way
    assert np.abs(preds["0"][9:] - preds["0.5"][9:]).max() > 1e-4
    result = CliRunner().invoke(app, ["stream", "run", "--data", str(d / "test.parquet"), "--prior", str(prior),
                                      "--target", "y", "--online-anchor", "2", "--out", str(tmp_path / "bad")])
    assert result.exit_code != 0 and "--online-anchor must be a number in [0, 1]" in str(result.exception)
    assert not (tmp_path / "bad").exists()

"""End to end on the analytic task: meta-train (and resume), then trials of every method."""

import json
import shutil

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import torch
from mcap.reader import make_reader

from mole_cli.config import meta_train_config, trial_config
from mole_cli.errors import MoleError
from mole_cli.io.checkpoint import load_model
from mole_cli.online.methods import METHODS
from mole_cli.stages.metatrain import SELECTION_EPOCH, meta_train
from mole_cli.stages.trial import run_trial

TIMING = {"step_ms", "plan_ms"}
QUICK = dict(iterations=2, epochs=3, steps_per_iteration=96, tasks_per_iteration=3, plain_epochs="best-val")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("mt") / "point"
    cfg = meta_train_config("point", "switch", "test", **QUICK)
    meta_train(cfg, out)
    return cfg, out


def test_meta_train_writes_models_log_and_state(trained):
    cfg, out = trained
    for name in ("prior.safetensors", "mbrl.safetensors", "training_log.parquet", "state.json",
                 "checkpoints/iter00-prior.safetensors", "checkpoints/iter01-mbrl.safetensors",
                 "data/train-iter00.parquet", "data/val-iter01.parquet"):
        assert (out / name).exists(), name
    log = pq.read_table(out / "training_log.parquet").to_pandas()
    assert set(log["iteration"]) == {0, 1}
    assert set(log["model"]) == {"prior", "mbrl"}
    assert {"epoch", "val_pre", "val_post", "data_size", "seconds"} <= set(log.columns)
    training = log[log["epoch"] != SELECTION_EPOCH]  # selection rows: each checkpoint on the newest windows
    assert list(training.groupby("iteration")["data_size"].max()) == [96, 192]
    params, model, meta = load_model(out / "prior.safetensors", expect_env="point", expect_family="switch")
    assert meta["kind"] == "prior" and json.loads(meta["training_config"])["iterations"] == 2
    assert json.loads((out / "state.json").read_text())["completed_iterations"] == 2
    # best-val: the plain model is the epoch with the lowest held-out loss (every preset: the last).
    assert cfg.plain_epochs == "best-val" and meta_train_config("point", "switch", "full").plain_epochs == "last"
    _, _, plain_meta = load_model(out / "mbrl.safetensors")
    epochs = training[(training["model"] == "mbrl") & (training["iteration"] == 1)].set_index("epoch")["val_pre"]
    chosen = int(plain_meta["selected_epoch"])
    assert 0 <= chosen <= cfg.epochs and (chosen == 0 or epochs[chosen] == epochs.min())


def test_meta_train_resumes_from_last_finished_iteration(trained, tmp_path):
    cfg, out = trained
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    # Pretend the run was killed during iteration 1: its files and state never landed.
    state = json.loads((copy / "state.json").read_text())
    state["completed_iterations"] = 1
    (copy / "state.json").write_text(json.dumps(state))
    for p in list((copy / "checkpoints").glob("iter01-*")) + list((copy / "data").glob("*iter01*")):
        p.unlink()
    meta_train(cfg, copy)
    a, _, _ = load_model(out / "prior.safetensors")
    b, _, _ = load_model(copy / "prior.safetensors")
    for k in a:
        assert (a[k] == b[k]).all(), k  # resumed run == uninterrupted run, bit for bit
    log = pq.read_table(copy / "training_log.parquet").to_pandas()
    assert sorted(set(log["iteration"])) == [0, 1]
    assert len(log) == len(pq.read_table(out / "training_log.parquet"))


def test_meta_train_refuses_a_different_config_in_the_same_dir(trained):
    cfg, out = trained
    other = meta_train_config("point", "switch", "test", **{**QUICK, "epochs": 4})
    with pytest.raises(MoleError, match="different config"):
        meta_train(other, out)


def _trial(trained, tmp_path, method, seed=0, name=None, steps=40):
    cfg, out = trained
    tc = trial_config(env="point", family="switch", schedule="aba", method=method, seed=seed, preset="test",
                      steps=steps, prior=str(out / "prior.safetensors"), plain=str(out / "mbrl.safetensors"))
    return run_trial(tc, tmp_path / (name or f"{method}-{seed}"), show_progress=False)


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_runs_and_writes_the_contract(trained, tmp_path, method):
    res = _trial(trained, tmp_path, method)
    s = json.loads((res.out / "summary.json").read_text())
    for key in ("env", "family", "schedule", "method", "seed", "steps", "return", "segment_returns", "n_components"):
        assert key in s
    assert s["steps"] == 40 and len(s["segment_returns"]) == 3
    assert abs(sum(s["segment_returns"]) - s["return"]) < 1e-6
    import mujoco

    assert s["versions"]["mujoco"] == mujoco.__version__ and s["versions"]["torch"] == torch.__version__
    table = pq.read_table(res.out / "steps.parquet")
    for col in ("t", "task", "segment", "reward", "cum_reward", "x", "active", "n_components", "posterior",
                "pred_mse", "step_ms"):
        assert col in table.column_names
    assert table.num_rows == 40
    if method != "mole":
        assert s["n_components"] == 1


def test_run_mcap_read_with_the_plain_library(trained, tmp_path):
    res = _trial(trained, tmp_path, "mole", steps=40)
    with open(res.out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "mole.run" in meta
        for key in ("schema_version", "env", "family", "schedule", "method", "seed", "steps", "dt", "config",
                    "prior_digest"):
            assert isinstance(meta["mole.run"][key], str), key
        counts, last_time = {}, {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic == "/mole/log":  # the events again, as protobuf foxglove.Log (test_foxglove.py)
                assert schema.name == "foxglove.Log" and channel.message_encoding == "protobuf"
                continue
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            body = json.loads(message.data)
            if channel.topic == "/mole/posterior":
                assert abs(sum(body["probs"]) - 1) < 1e-5
                assert len(body["probs"]) == body["n_components"]
            if channel.topic in last_time:
                assert message.log_time > last_time[channel.topic]
            last_time[channel.topic] = message.log_time
    assert counts["/mole/step"] == counts["/mole/posterior"] == counts["/mole/plan"] == 40


@pytest.mark.parametrize("method", list(METHODS))
def test_same_seed_same_numbers(trained, tmp_path, method):
    a = _trial(trained, tmp_path, method, seed=3, name="a")
    b = _trial(trained, tmp_path, method, seed=3, name="b")
    ta = pq.read_table(a.out / "steps.parquet")
    tb = pq.read_table(b.out / "steps.parquet")
    cols = [c for c in ta.column_names if c not in TIMING]
    assert ta.select(cols).equals(tb.select(cols))
    sa = json.loads((a.out / "summary.json").read_text())
    sb = json.loads((b.out / "summary.json").read_text())
    for s in (sa, sb):
        s.pop("wall_s")
        s.pop("model_file", None)
    assert sa == sb
    c = _trial(trained, tmp_path, method, seed=4, name="c")
    assert not pq.read_table(c.out / "steps.parquet").select(cols).equals(ta.select(cols))


def test_finished_run_is_not_overwritten_without_force(trained, tmp_path):
    res = _trial(trained, tmp_path, "mbrl", name="same")
    before = (res.out / "steps.parquet").read_bytes()
    with pytest.raises(MoleError, match="--force"):
        _trial(trained, tmp_path, "mbrl", name="same")
    assert (res.out / "steps.parquet").read_bytes() == before


def test_wrong_env_prior_is_a_clean_error(trained, tmp_path):
    cfg, out = trained
    tc = trial_config(env="crawler", family="cripple", schedule="crippled", method="mole", seed=0, preset="test",
                      steps=5, prior=str(out / "prior.safetensors"), plain="")
    with pytest.raises(MoleError) as info:
        run_trial(tc, tmp_path / "x", show_progress=False)
    assert "point" in str(info.value) and "\n" not in str(info.value)


def test_more_iterations_continue_a_finished_run(trained, tmp_path):
    cfg, out = trained
    copy = tmp_path / "longer"
    shutil.copytree(out, copy)
    meta_train(meta_train_config("point", "switch", "test", **{**QUICK, "iterations": 3}), copy)
    assert json.loads((copy / "state.json").read_text())["completed_iterations"] == 3
    log = pq.read_table(copy / "training_log.parquet").to_pandas()
    assert sorted(set(log["iteration"])) == [0, 1, 2]
    assert (copy / "checkpoints" / "iter02-prior.safetensors").exists()
    old = pq.read_table(out / "training_log.parquet").to_pandas()
    # earlier iterations untouched (the checkpoint-selection rows are rescored on the newest windows)
    kept = log[(log["iteration"] < 2) & (log["epoch"] != SELECTION_EPOCH)].drop(columns="seconds").reset_index(drop=True)
    old = old[old["epoch"] != SELECTION_EPOCH]
    assert kept.equals(old.drop(columns="seconds").reset_index(drop=True))
    with pytest.raises(MoleError, match="different config"):  # fewer than finished: not a continuation
        meta_train(meta_train_config("point", "switch", "test", **{**QUICK, "iterations": 1}), copy)


def test_a_run_from_before_a_setting_existed_still_resumes(trained, tmp_path):
    cfg, out = trained
    copy = tmp_path / "older"
    shutil.copytree(out, copy)
    state = json.loads((copy / "state.json").read_text())
    del state["config"]["precision"]  # written by a version without the setting
    (copy / "state.json").write_text(json.dumps(state))
    meta_train(cfg, copy)  # same defaults: accepted (already finished, nothing to do)
    with pytest.raises(MoleError, match="precision"):
        meta_train(meta_train_config("point", "switch", "test", **{**QUICK, "precision": "bf16"}), copy)


def _summary_config(res) -> dict:
    return json.loads(json.loads((res.out / "summary.json").read_text())["config"])


def test_trial_adapts_with_the_priors_step_and_window(trained, tmp_path):
    cfg, out = trained
    assert cfg.inner_lr == 0.1 and cfg.k == 8
    _, _, meta = load_model(out / "prior.safetensors")
    assert json.loads(meta["training_config"])["inner_lr"] == 0.1
    base = dict(env="point", family="switch", schedule="aba", method="kshot", seed=0, preset="test", steps=30,
                prior=str(out / "prior.safetensors"), plain=str(out / "mbrl.safetensors"))
    own = run_trial(trial_config(**base), tmp_path / "own", show_progress=False)
    c = _summary_config(own)
    assert (c["lr"], c["k"], c["settings_from_model"]) == (0.1, 8, ["k", "lr", "heights"])
    assert c["heights"] == cfg.heights == "world"  # observed as the model was trained
    assert c["score"] == "shaped" and c["control_dt"] == 0.1  # which score planned is recorded
    same = run_trial(trial_config(**base, lr=0.1), tmp_path / "same", show_progress=False)
    assert _summary_config(same)["settings_from_model"] == ["k", "heights"]  # the explicit value is recorded as given
    other = run_trial(trial_config(**base, lr=0.01), tmp_path / "other", show_progress=False)
    rows = lambda r: pq.read_table(r.out / "steps.parquet").column("pred_mse").to_pylist()  # noqa: E731
    assert rows(own) == rows(same)  # the prior's η is what k-shot adapted with
    assert rows(own) != rows(other)


def test_a_trial_measures_heights_as_its_model_was_trained_unless_told(trained, tmp_path):
    from mole_cli.io.checkpoint import save_model, user_metadata

    cfg, out = trained
    params, model, meta = load_model(out / "prior.safetensors")
    tc = json.loads(meta["training_config"])
    tc["heights"] = "ground"
    ground = tmp_path / "ground.safetensors"
    save_model(ground, params, model, {**user_metadata(meta), "training_config": json.dumps(tc)})
    del tc["heights"]  # a model from before heights were recorded: the world's
    old = tmp_path / "old.safetensors"
    save_model(old, params, model, {**user_metadata(meta), "training_config": json.dumps(tc)})
    base = dict(env="point", family="switch", schedule="aba", method="kshot", seed=0, preset="test", steps=5,
                prior=str(old), plain=str(out / "mbrl.safetensors"))
    c = _summary_config(run_trial(trial_config(**base), tmp_path / "old", show_progress=False))
    assert c["heights"] == "world" and "heights" in c["settings_from_model"]
    c = _summary_config(run_trial(trial_config(**base, heights="ground"), tmp_path / "told", show_progress=False))
    assert c["heights"] == "ground" and "heights" not in c["settings_from_model"]  # an override, recorded as given
    c = _summary_config(run_trial(trial_config(**{**base, "prior": str(ground)}), tmp_path / "ground", show_progress=False))
    assert c["heights"] == "ground" and "heights" in c["settings_from_model"]  # a ground-trained model observes so


def test_a_plain_model_adapts_online_with_the_papers_step(trained, tmp_path):
    cfg, out = trained
    res = _trial(trained, tmp_path, "mbrl-online", steps=20)
    assert _summary_config(res)["lr"] == 0.01


def test_a_model_trained_at_another_control_rate_is_refused(trained, tmp_path):
    from mole_cli.io.checkpoint import save_model, user_metadata

    cfg, out = trained
    params, model, meta = load_model(out / "prior.safetensors")
    tc = json.loads(meta["training_config"])
    tc["control_dt"] = 0.05
    meta = user_metadata(meta) | {"training_config": json.dumps(tc)}
    save_model(tmp_path / "slow.safetensors", params, model, meta)
    bad = trial_config(env="point", family="switch", schedule="aba", method="kshot", seed=0, preset="test",
                       steps=10, prior=str(tmp_path / "slow.safetensors"), plain=str(out / "mbrl.safetensors"))
    with pytest.raises(MoleError, match="control step of 0.05 s") as info:
        run_trial(bad, tmp_path / "t", show_progress=False)
    assert "\n" not in str(info.value) and not (tmp_path / "t").exists()


def test_checkpoint_selection_picks_the_best_held_out_iteration():
    from mole_cli.stages.metatrain import select_iteration

    def row(it, post, epoch=SELECTION_EPOCH, model="prior"):
        return dict(iteration=it, epoch=epoch, model=model, val_post=post)

    log = [row(0, 0.30), row(1, 0.21), row(2, 0.25), row(2, 0.01, epoch=-1), row(3, 0.05, model="mbrl")]
    assert select_iteration(log) == 1
    assert select_iteration(log + [row(3, 0.21)]) == 3  # a tie goes to the later iteration
    assert select_iteration([row(0, float("nan")), row(1, 0.4)]) == 1
    with pytest.raises(MoleError, match="no checkpoint-selection rows"):
        select_iteration([row(0, 0.1, epoch=-1)])


def test_meta_train_ships_the_selected_prior(trained):
    cfg, out = trained
    state = json.loads((out / "state.json").read_text())
    log = pq.read_table(out / "training_log.parquet").to_pylist()
    from mole_cli.stages.metatrain import select_iteration

    chosen = select_iteration(log)
    assert state["selected_iteration"] == chosen
    assert sorted(r["iteration"] for r in log if r["epoch"] == SELECTION_EPOCH) == [0, 1]
    shipped, _, meta = load_model(out / "prior.safetensors")
    ckpt, _, _ = load_model(out / "checkpoints" / f"iter{chosen:02d}-prior.safetensors")
    assert meta["selected_iteration"] == str(chosen)
    assert all(bool((shipped[k] == ckpt[k]).all()) for k in ckpt)


def test_a_plain_model_given_as_the_prior_is_refused_before_anything_is_written(trained, tmp_path):
    cfg, out = trained
    bad = trial_config(env="point", family="switch", schedule="aba", method="kshot", seed=0, preset="test",
                       steps=10, prior=str(out / "mbrl.safetensors"), plain=str(out / "mbrl.safetensors"))
    with pytest.raises(MoleError, match="is a 'mbrl' model; method kshot needs a MAML prior") as info:
        run_trial(bad, tmp_path / "t", show_progress=False)
    assert "\n" not in str(info.value) and not (tmp_path / "t").exists()


def test_a_learned_inner_step_is_saved_loaded_and_used_exactly(tmp_path):
    from mole_cli.io.checkpoint import LEARNED_STEP_KEY, training_settings
    from mole_cli.stages.trial import resolve_trial

    out = tmp_path / "learned"
    meta_train(meta_train_config("point", "switch", "test", inner_step="learned", **QUICK), out)
    params, _, meta = load_model(out / "prior.safetensors")
    steps = training_settings(meta)["inner_lr"]
    assert isinstance(steps, dict) and set(steps) == set(params)
    assert steps == json.loads(meta[LEARNED_STEP_KEY])  # floats round-trip exactly through JSON
    assert any(v != 0.1 for v in steps.values())  # learned, not the starting η
    cfg = resolve_trial(trial_config(env="point", family="switch", schedule="aba", method="kshot", seed=0,
                                     preset="test", steps=10, prior=str(out / "prior.safetensors")))
    assert cfg.lr == steps and "lr" in cfg.settings_from_model
    res = run_trial(cfg, tmp_path / "t", show_progress=False)
    assert _summary_config(res)["lr"] == steps
    with pytest.raises(MoleError, match="inner step"):
        meta_train_config("point", "switch", "test", inner_step="sometimes")


def test_a_clipped_inner_step_is_recorded_and_trains_another_prior(tmp_path, trained):
    cfg, plain_run = trained
    out = tmp_path / "clipped"
    clipped = meta_train_config("point", "switch", "test", inner_max_grad_norm=1e-3, **QUICK)
    meta_train(clipped, out)
    _, _, meta = load_model(out / "prior.safetensors")
    assert json.loads(meta["training_config"])["inner_max_grad_norm"] == 1e-3
    assert json.loads((out / "state.json").read_text())["config"]["inner_max_grad_norm"] == 1e-3
    a = pq.read_table(plain_run / "training_log.parquet").to_pandas()
    b = pq.read_table(out / "training_log.parquet").to_pandas()
    first = lambda log: log[(log.iteration == 0) & (log.model == "prior")].val_post.iloc[0]  # noqa: E731
    assert first(a) != first(b)  # a step clipped to 1e-3 barely moves: another meta-objective


def test_meta_train_logs_the_training_log_to_tensorboard(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from mole_cli.cli import main

    board = tmp_path / "tb"
    with pytest.raises(SystemExit) as exit_info:
        main(["meta-train", "--env", "point", "--family", "switch", "--preset", "test", "--iterations", "2",
              "--epochs", "3", "--out", str(tmp_path / "run"), "--tensorboard", str(board)])
    assert exit_info.value.code == 0
    events = EventAccumulator(str(board))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"prior/train_loss", "prior/val_post", "mbrl/train_loss", "adaptation/prior_post_over_pre",
            "adaptation/prior_over_plain", "collect/mean_return"} <= tags
    log = pd.read_parquet(tmp_path / "run" / "training_log.parquet")
    prior = log[(log.model == "prior") & (log.epoch >= 0)].sort_values(["iteration", "epoch"])
    logged = [e.value for e in events.Scalars("prior/train_loss")]
    np.testing.assert_allclose(logged, prior["train_loss"].to_numpy(), rtol=1e-6)
    assert [e.step for e in events.Scalars("prior/train_loss")] == [3 * i + e for i, e in zip(prior.iteration, prior.epoch)]
    ends = log[log.epoch == -1].set_index(["iteration", "model"])
    ratios = [e.value for e in events.Scalars("adaptation/prior_post_over_pre")]
    np.testing.assert_allclose(ratios, [ends.loc[(i, "prior"), "val_post"] / ends.loc[(i, "prior"), "val_pre"]
                                        for i in range(2)], rtol=1e-6)


def test_random_steps_sets_the_random_data_of_iteration_0_only(tmp_path):
    from mole_cli.io.rollouts import RolloutBuffer

    out = tmp_path / "random"
    meta_train(meta_train_config("point", "switch", "test", **{**QUICK, "random_steps": 320}), out)
    rollout_steps = QUICK["steps_per_iteration"] // QUICK["tasks_per_iteration"]  # 32
    first, second = (RolloutBuffer.load(out / "data" / f"train-iter0{i}.parquet") for i in (0, 1))
    assert first.n_rollouts == 10 and len(first) == 320  # ceil(320 / 32) rollouts of the usual length
    assert second.n_rollouts == QUICK["tasks_per_iteration"] and len(second) == QUICK["steps_per_iteration"]
    assert RolloutBuffer.load(out / "data" / "val-iter00.parquet").n_rollouts == 1  # 10% of 10
    assert meta_train_config("point", "switch", "paper").random_steps is None  # the paper: one iteration's


def test_collection_precision_auto_is_resolved_before_it_is_recorded(monkeypatch):
    import mole_cli.runtime as runtime

    for native, want in ((True, "bf16"), (False, "fp32")):
        monkeypatch.setattr(runtime, "native_bf16", lambda device="cpu", cpuinfo=None, native=native: native)
        assert meta_train_config("point", "switch", "paper").precision == want
        assert meta_train_config("point", "switch", "default").precision == want
        assert meta_train_config("point", "switch", "paper", precision="fp32").precision == "fp32"  # given wins
        assert meta_train_config("point", "switch", "test", precision="auto").precision == want  # --precision auto
        assert meta_train_config("point", "switch", "full").precision == want  # no preset fixes bf16


def test_prior_epochs_sets_the_maml_passes_only(tmp_path):
    out = tmp_path / "prior-epochs"
    meta_train(meta_train_config("point", "switch", "test", **{**QUICK, "iterations": 1, "prior_epochs": 5}), out)
    log = pq.read_table(out / "training_log.parquet").to_pandas()
    epochs = log[log["epoch"] > 0].groupby("model")["epoch"].max()
    assert epochs["prior"] == 5 and epochs["mbrl"] == QUICK["epochs"]
    _, _, meta = load_model(out / "prior.safetensors")
    assert json.loads(meta["training_config"])["prior_epochs"] == 5
    assert meta_train_config("point", "switch", "paper").prior_epochs is None  # the paper: the same epochs


def test_prior_init_plain_starts_meta_learning_from_the_plain_model(tmp_path, monkeypatch):
    import mole_cli.stages.metatrain as metatrain

    starts = []
    real = metatrain.train_prior

    def spy(model, params, *args, **kwargs):
        starts.append({n: v.clone() for n, v in params.items()})
        return real(model, params, *args, **kwargs)

    monkeypatch.setattr(metatrain, "train_prior", spy)
    out = tmp_path / "warm"
    meta_train(meta_train_config("point", "switch", "test", **{**QUICK, "prior_init": "plain"}), out)
    plain0, _, _ = load_model(out / "checkpoints" / "iter00-mbrl.safetensors")
    prior0, _, _ = load_model(out / "checkpoints" / "iter00-prior.safetensors")
    assert all(torch.equal(starts[0][n], plain0[n]) for n in plain0)  # iteration 0 starts from the fitted plain model
    assert all(torch.equal(starts[1][n], prior0[n]) for n in prior0)  # later ones from the prior, as in the paper
    with pytest.raises(MoleError, match="prior-init"):
        meta_train_config("point", "switch", "test", prior_init="zeros")


def test_a_training_set_is_recorded_in_the_prior_and_its_held_out_tasks_come_from_it(tmp_path, monkeypatch):
    import tasks
    from mole_cli.diagnostics import adaptation
    from mole_cli.io.checkpoint import training_settings

    out = tmp_path / "steep"
    quick = dict(QUICK, iterations=1, steps_per_iteration=64, tasks_per_iteration=2, random_steps=128)
    meta_train(meta_train_config("cheetah", "slopes", "test", train_set="steep", **quick), out)
    _, _, meta = load_model(out / "prior.safetensors")
    assert training_settings(meta)["train_set"] == "steep"
    assert training_settings({})["train_set"] == "paper"  # files from before the setting: the paper's
    with pytest.raises(MoleError, match="unknown training set 'steep' for family 'switch'"):
        meta_train(meta_train_config("point", "switch", "test", train_set="steep", **QUICK), tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    made = []
    real_make = tasks.ENVS["cheetah"].make

    def spy(self, family, schedule=None, **kw):
        made.append(kw.get("train_set"))
        return real_make(family, schedule, **kw)

    monkeypatch.setattr(type(tasks.ENVS["cheetah"]), "make", spy)
    held = adaptation.held_out_rollouts("cheetah", "slopes", out / "prior.safetensors", out / "mbrl.safetensors",
                                        n_tasks=1, steps=40, precision="fp32")
    assert made[0] == "steep" and held is not None

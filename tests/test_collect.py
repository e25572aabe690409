"""`mole collect`: MPC on a model collects with the model's own settings, and the file says which."""

import json

import pyarrow.parquet as pq
import pytest

from mole_cli.cli import main
from mole_cli.config import meta_train_config
from mole_cli.errors import MoleError
from mole_cli.io.checkpoint import load_model, save_model, user_metadata
from mole_cli.stages.collect import collect_to_parquet
from mole_cli.stages.metatrain import meta_train


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    out = tmp_path_factory.mktemp("mt") / "point"
    meta_train(meta_train_config("point", "switch", "test", iterations=1, epochs=2, steps_per_iteration=64,
                                 tasks_per_iteration=2), out)
    return out / "prior.safetensors"


def _resaved(prior, path, **training):
    params, model, meta = load_model(prior)
    tc = json.loads(meta["training_config"]) | training
    save_model(path, params, model, {**user_metadata(meta), "training_config": json.dumps(tc)})
    return path


def _collect(model, out, **kw):
    args = dict(env="point", family="switch", rollouts=1, steps=24, policy="mpc", model_path=model, seed=0,
                out=out, force=False)
    return collect_to_parquet(**(args | kw))


def _settings(path):
    return json.loads(pq.read_schema(path).metadata[b"mole.buffer"])["settings"]


def _actions(path):
    return pq.read_table(path).column("action").to_pylist()


def test_mpc_collection_adapts_with_the_priors_step_and_window_and_records_them(prior, tmp_path):
    _, _, meta = load_model(prior)
    trained = json.loads(meta["training_config"])
    own = _settings(_collect(prior, tmp_path / "own.parquet"))
    assert (own["method"], own["k"], own["lr"]) == ("kshot", trained["k"], trained["inner_lr"]) == ("kshot", 8, 0.1)
    assert (own["planner"], own["score"], own["heights"], own["train_set"]) == (
        trained["planner"], trained["score"], "world", "paper")
    assert own["model_sha256"] and own["seed"] == 0 and own["env"] == "point"
    again = _collect(_resaved(prior, tmp_path / "same.safetensors"), tmp_path / "same.parquet")
    other = _collect(_resaved(prior, tmp_path / "slow.safetensors", inner_lr=0.01), tmp_path / "slow.parquet")
    assert _actions(tmp_path / "own.parquet") == _actions(again)  # the same settings: the same data
    assert _actions(tmp_path / "own.parquet") != _actions(other)  # the file's η is the one k-shot steps with
    assert _settings(other)["lr"] == 0.01


def test_mpc_collection_observes_heights_as_the_model_was_trained_unless_told(prior, tmp_path):
    ground = _resaved(prior, tmp_path / "ground.safetensors", heights="ground")
    assert _settings(_collect(ground, tmp_path / "g.parquet"))["heights"] == "ground"
    assert _settings(_collect(ground, tmp_path / "w.parquet", heights="world"))["heights"] == "world"
    assert _settings(_collect(prior, tmp_path / "p.parquet", planner="rs"))["planner"] == "rs"


def test_a_model_at_another_control_rate_is_refused_before_anything_is_written(prior, tmp_path):
    slow = _resaved(prior, tmp_path / "slow.safetensors", control_dt=0.05)
    with pytest.raises(MoleError, match="control step of 0.05 s"):
        _collect(slow, tmp_path / "x.parquet")
    assert not (tmp_path / "x.parquet").exists()


def test_random_collection_records_its_settings_and_refuses_an_unknown_training_set(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    with pytest.raises(SystemExit) as exit_info:
        main(["collect", "--env", "point", "--family", "switch", "--rollouts", "1", "--steps", "5",
              "--train-set", "zzz", "--out", str(out)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "valid choices" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    with pytest.raises(SystemExit) as exit_info:
        main(["collect", "--env", "point", "--family", "switch", "--rollouts", "1", "--steps", "5",
              "--heights", "ground", "--out", str(out)])
    assert exit_info.value.code == 0
    assert _settings(out) == {"env": "point", "family": "switch", "policy": "random", "seed": 0,
                              "train_set": "paper", "heights": "ground", "planner": None}


@pytest.mark.parametrize("name, fragment", [("folder.parquet", "is a directory; give a file path"),
                                            ("r.csv", "give an --out ending in .parquet")])
def test_an_output_that_cannot_hold_rollouts_is_refused_even_with_force(tmp_path, capsys, name, fragment):
    (tmp_path / "folder.parquet").mkdir()
    with pytest.raises(SystemExit) as exit_info:
        main(["collect", "--env", "point", "--family", "switch", "--rollouts", "1", "--steps", "5",
              "--out", str(tmp_path / name), "--force"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and fragment in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.parquet"]
    assert not any((tmp_path / "folder.parquet").iterdir())


def test_planning_options_with_random_actions_are_refused(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    with pytest.raises(SystemExit) as exit_info:
        main(["collect", "--env", "point", "--family", "switch", "--rollouts", "1", "--steps", "5",
              "--candidates", "50", "--horizon", "3", "--out", str(out)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "--candidates, --horizon only apply to --policy mpc" in err
    assert not out.exists()

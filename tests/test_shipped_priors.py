"""The priors that ship with the package: loadable for their env, and every method runs on them."""

import json

import pyarrow.parquet as pq
import pytest

import tasks
from mole_cli.config import trial_config, working_planner
from mole_cli.io.checkpoint import load_model
from mole_cli.online.methods import METHODS
from mole_cli.stages.models import PRIORS_DIR, shipped_model
from mole_cli.stages.trial import run_trial

SHIPPED = [("cheetah", "malfunction", "alternate500"), ("cheetah", "slopes", "landscape"),
           ("crawler", "cripple", "alternate500")]
#: The crawler's prior starts from its plain model's weights at the paper's η (from those weights
#: η = 0.1 diverged; docs/results/locomotion.md, ninth round); the cheetah priors use the full preset's.
PRIOR_SETTINGS = {"crawler": dict(inner_lr=0.01, prior_init="plain")}
FULL_PRIOR = dict(inner_lr=0.1, prior_init="random")


@pytest.mark.parametrize("env, family, schedule", SHIPPED)
def test_shipped_models_load_for_their_env(env, family, schedule):
    e = tasks.ENVS[env].make(family)
    for kind in ("prior", "mbrl"):
        params, model, meta = load_model(shipped_model(env, family, kind), expect_env=env, expect_family=family,
                                         expect_obs_dim=e.observation_space.shape[0],
                                         expect_action_dim=e.action_space.shape[0])
        assert meta["kind"] == kind
        trained = json.loads(meta["training_config"])
        assert trained["control_dt"] == e.dt  # trained on today's tasks, at their rate
        if kind == "prior":
            expected = PRIOR_SETTINGS.get(env, FULL_PRIOR)
            assert trained["inner_lr"] == expected["inner_lr"] and trained["score"] == "shaped"
            assert trained.get("prior_init", "random") == expected["prior_init"]
            assert trained["planner"] == working_planner(env) and trained["k"] == 64  # the full preset's
            assert meta["selected_iteration"].isdigit()
        assert (PRIORS_DIR / f"{env}-{family}" / "training_log.parquet").exists()
        assert "mole meta-train" in (PRIORS_DIR / f"{env}-{family}" / "TRAINING.md").read_text()


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("env, family, schedule", SHIPPED)
def test_every_method_runs_on_every_env(env, family, schedule, method, tmp_path):
    cfg = trial_config(env=env, family=family, schedule=schedule, method=method, seed=0, preset="test", steps=12,
                       prior=str(shipped_model(env, family, "prior")), plain=str(shipped_model(env, family, "mbrl")))
    res = run_trial(cfg, tmp_path / "run", show_progress=False)
    assert res.summary["steps"] == 12
    table = pq.read_table(tmp_path / "run" / "steps.parquet")
    assert table.num_rows == 12
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["method"] == method

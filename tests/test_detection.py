"""diagnostics.detection: replaying a recorded trial's transitions through an online method."""

import numpy as np
import pandas as pd
import pytest

from mole_cli.diagnostics.detection import (
    grid_settings,
    load_stream,
    parse_grid,
    replay,
    run_lengths,
)
from mole_cli.errors import MoleError


def test_grid_is_every_combination():
    assert parse_grid("") == [{}]
    assert parse_grid("a=1|2; b=x") == [{"a": "1", "b": "x"}, {"a": "2", "b": "x"}]
    with pytest.raises(MoleError, match="key=v1"):
        parse_grid("a")


def test_run_lengths_name_who_planned_when():
    assert run_lengths([0, 0, 1, 1, 1, 0], offset=10) == "c0@10-11 c1@12-14 c0@15-15"


def test_missing_steps_table_is_a_one_line_error(tmp_path):
    with pytest.raises(MoleError, match="no steps.parquet"):
        load_stream(tmp_path)


def test_replay_of_a_real_stream(tmp_path):
    import tasks
    from mole_cli.io.checkpoint import load_model
    from mole_cli.stages.models import shipped_model

    env = tasks.ENVS["cheetah"].make("malfunction", schedule="normal:60,sign-negative:60")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    rows = []
    for t in range(120):
        a = rng.uniform(env.action_space.low, env.action_space.high)
        rows.append(dict(obs=obs.tolist(), action=a.tolist(), task="normal" if t < 60 else "sign-negative"))
        obs, *_ = env.step(a)
    pd.DataFrame(rows).to_parquet(tmp_path / "steps.parquet")
    o, a, names = load_stream(tmp_path)
    assert o.shape == (120, 21) and a.shape == (120, 6) and names[59:61] == ["normal", "sign-negative"]
    params, model, _ = load_model(shipped_model("cheetah", "malfunction", "prior"))
    mole = replay(o, a, names, model, params, k=8, lr=0.1, mixture={"score_window": 1, "sigma2": 1.0})
    kshot = replay(o, a, names, model, params, k=8, lr=0.1, mixture={}, method="kshot")
    assert 0.0 < mole["matching"] <= 1.0 and mole["components"] >= 1
    assert kshot["components"] == 1 and kshot["switches"] == 0
    assert np.isfinite(mole["preq_loss"]) and mole["preq_loss"] != kshot["preq_loss"]
    assert mole["trace"].startswith("c0@")
    # Replaying the actuator gains (the mixture is found inside the wrapper that folds them in):
    # without a detector the incumbent's gains follow the reversal, a component per task with one.
    follow = replay(o, a, names, model, params, k=8, lr=0.1, adapt="gains", gain_lr=3.0, mixture={})
    detect = replay(o, a, names, model, params, k=8, lr=0.1, adapt="gains", gain_lr=3.0,
                    mixture={"detector": "cusum", "cusum_threshold": 10.0, "proposal_steps": 5})
    assert follow["components"] == 1 and follow["preq_loss"] != mole["preq_loss"]
    assert detect["components"] == 2 and int(detect["first_switches"].split()[0]) > 60
    assert detect["matching"] > 0.9


def test_a_grid_point_is_validated_with_the_fixed_settings_and_overrides_them():
    # adapt_from_change needs a detector, which the fixed --mixture gives.
    assert grid_settings("detector=cusum,sigma2=4", {"adapt_from_change": "1", "sigma2": "1"}) == {
        "detector": "cusum", "sigma2": 1.0, "adapt_from_change": True}
    with pytest.raises(MoleError, match="needs a detector"):
        grid_settings("", {"adapt_from_change": "1"})

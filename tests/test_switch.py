"""diagnostics.switch: the true-simulator planner on the old task's dynamics after a switch."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import tasks
from mole_cli.diagnostics.locomotion import OraclePlanner
from mole_cli.diagnostics.switch import app, parse_delays
from mole_cli.errors import MoleError
from mole_cli.planning.planner import PlannerConfig


@pytest.mark.parametrize("env_name,family,schedule", [("cheetah", "malfunction", "sign-negative"),
                                                      ("crawler", "cripple", "crippled")])
def test_a_state_shown_from_its_observation_steps_on_as_the_original(env_name, family, schedule):
    rng = np.random.default_rng(0)
    a, b = (tasks.ENVS[env_name].make(family, schedule) for _ in range(2))
    obs, _ = a.reset(seed=1)
    b.reset(seed=2)
    for _ in range(30):
        obs, *_ = a.step(rng.uniform(a.action_space.low, a.action_space.high))
    np.testing.assert_allclose(b.show_state(obs), obs, atol=1e-9)
    for _ in range(10):
        act = rng.uniform(a.action_space.low, a.action_space.high)
        np.testing.assert_allclose(b.step(act)[0], a.step(act)[0], atol=1e-9)


def test_a_planner_that_believes_the_old_task_acts_as_the_oracle_of_the_old_task():
    rng = np.random.default_rng(0)
    truth = tasks.ENVS["cheetah"].make("malfunction", "sign-negative")
    old = tasks.ENVS["cheetah"].make("malfunction", "normal")
    obs, _ = truth.reset(seed=0)
    old.reset(seed=0)
    for _ in range(20):
        obs, *_ = truth.step(rng.uniform(-1, 1, 6))
    old.show_state(obs)
    config = PlannerConfig(n_candidates=32, horizon=4)
    stale = OraclePlanner(truth, config, seed=0, score="shaped", belief=old)(obs)
    oracle_of_old = OraclePlanner(old, config, seed=0, score="shaped")(obs)
    oracle_of_truth = OraclePlanner(truth, config, seed=0, score="shaped")(obs)
    np.testing.assert_array_equal(stale, oracle_of_old)
    assert not np.array_equal(stale, oracle_of_truth)


def test_delays_parse():
    assert parse_delays("0, 10,25") == [0, 10, 25]
    for bad in ("", "-1", "a,2"):
        with pytest.raises(MoleError, match="--delays"):
            parse_delays(bad)


def _recorded_run(path, env_name="cheetah", family="malfunction", schedule="normal:20,sign-negative:20"):
    env = tasks.ENVS[env_name].make(family, schedule)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    rows = []
    for _ in range(40):
        a = rng.uniform(env.action_space.low, env.action_space.high)
        nxt, reward, _, _, info = env.step(a)
        rows.append(dict(obs=obs.tolist(), action=a.tolist(), task=info["task"], reward=reward))
        obs = nxt
    path.mkdir()
    pd.DataFrame(rows).to_parquet(path / "steps.parquet")
    (path / "config.json").write_text(json.dumps(dict(env=env_name, family=family, schedule=schedule)))
    return rows


def test_stale_reports_the_recorded_outcome_then_one_row_per_delay(tmp_path):
    rows = _recorded_run(tmp_path / "run")
    out = tmp_path / "rows.json"
    result = CliRunner().invoke(app, ["stale", "--run", str(tmp_path / "run"), "--delays", "0,2", "--steps", "3",
                                      "--candidates", "8", "--json", str(out)])
    assert result.exit_code == 0, result.output
    table = json.loads(out.read_text())
    assert [r["planner"] for r in table] == ["recorded", "oracle", "oracle"]
    assert [r["delay"] for r in table] == ["-", 0, 2]
    assert all(r["at"] == 20 and r["switch"] == "normal->sign-negative" for r in table)
    assert table[0]["ret"] == pytest.approx(sum(r["reward"] for r in rows[20:23]))
    assert table[1]["ret"] != table[2]["ret"]  # two steps of the old motors change what it does


@pytest.mark.parametrize("args,message", [
    (["--at", "5"], "not a switch"),
    (["--delays", "-3"], "--delays"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    _recorded_run(tmp_path / "run")
    proc = subprocess.run([sys.executable, "-m", "mole_cli.diagnostics.switch", "stale", "--run",
                           str(tmp_path / "run"), "--steps", "1", *args], capture_output=True, text=True)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_a_spatial_family_is_refused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    pd.DataFrame([dict(obs=[0.0] * 21, task="flat", reward=0.0)]).to_parquet(run / "steps.parquet")
    (run / "config.json").write_text(json.dumps(dict(env="cheetah", family="slopes")))
    result = CliRunner().invoke(app, ["stale", "--run", str(run)])
    assert isinstance(result.exception, MoleError) and "changes along x" in str(result.exception)


def test_the_recorded_progress_is_along_the_new_tasks_heading(tmp_path):
    rows = _recorded_run(tmp_path / "run", "crawler", "cripple", "normal:20,turn:20")
    out = tmp_path / "rows.json"
    result = CliRunner().invoke(app, ["stale", "--run", str(tmp_path / "run"), "--delays", "0", "--steps", "3",
                                      "--candidates", "4", "--json", str(out)])
    assert result.exit_code == 0, result.output
    names = list(tasks.ENVS["crawler"].make("cripple").obs_names)
    com_y = names.index("com_y")
    moved_y = rows[23]["obs"][com_y] - rows[20]["obs"][com_y]  # "turn" heads toward +y
    assert json.loads(out.read_text())[0]["progress_m"] == pytest.approx(moved_y)

"""The tasks' locomotion contract: whole-body centre of mass, planner score apart from the reported
reward, the crawler's servos and limits, the true-simulator planner's rollouts, and the
locomotion diagnostics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

import tasks
from mole_cli.diagnostics.locomotion import (
    OraclePlanner,
    _spearman,
    oracle_episode,
    ranking_correlation,
)
from mole_cli.errors import MoleError
from mole_cli.planning.planner import PlannerConfig
from tasks import cheetah, crawler
from tasks.base import SCORES


def _body_com(model, data) -> np.ndarray:
    mass = model.body_mass[1:, None]
    return (mass * data.xipos[1:]).sum(0) / mass.sum()


@pytest.mark.parametrize("env_name,family,cols", [("cheetah", "malfunction", slice(18, 21)),
                                                   ("crawler", "cripple", slice(37, 40))])
def test_centre_of_mass_is_the_whole_robots(env_name, family, cols):
    env = tasks.ENVS[env_name].make(family, "normal")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        np.testing.assert_allclose(obs[cols], _body_com(env.model, env.data), atol=1e-9)
    torso = env.data.xipos[env.model.body("torso").id]
    assert np.abs(obs[cols] - torso).max() > 1e-3  # the torso's own centre of mass is another point


def test_cheetah_reward_uses_the_whole_body_com_progress():
    env = tasks.ENVS["cheetah"].make("malfunction", "normal")
    obs, _ = env.reset(seed=1)
    action = np.full(6, 0.3)
    before = _body_com(env.model, env.data)[0]
    nxt, reward, *_ = env.step(action)
    after = _body_com(env.model, env.data)[0]
    assert reward == pytest.approx((after - before) / env.dt - cheetah.CTRL_COST * np.sum(action ** 2))


def test_tasks_run_at_100_hz_and_other_rates_stay_reachable():
    for name, family in (("cheetah", "malfunction"), ("crawler", "cripple")):
        env = tasks.ENVS[name].make(family, "normal")
        env.reset(seed=0)
        assert env.dt == 0.01 and env.frame_skip == 1
        env.step(np.zeros(env.action_space.shape))
        assert env.data.time == pytest.approx(0.01)
        slow = tasks.ENVS[name].make(family, "normal", control_dt=0.05)
        slow.reset(seed=0)
        slow.step(np.zeros(slow.action_space.shape))
        assert slow.frame_skip == 5 and slow.data.time == pytest.approx(0.05)


def test_cheetah_score_penalises_pitch_and_paper_score_is_the_reward():
    env = tasks.ENVS["cheetah"].make("malfunction", "normal")
    obs, _ = env.reset(seed=0)
    o = torch.as_tensor(np.tile(obs, (3, 1)))
    a = torch.zeros(3, 6, dtype=torch.float64)
    n = o.clone()
    n[:, cheetah.PITCH] = torch.tensor([0.0, math.pi / 2, math.pi], dtype=torch.float64)
    reward = env.reward(o, a, n, {})
    assert torch.equal(env.score(o, a, n, {}, "paper"), reward)
    shaped = env.score(o, a, n, {}, "shaped")
    np.testing.assert_allclose((reward - shaped).numpy(), cheetah.POSTURE_WEIGHT * np.array([0.0, 1.0, 2.0]),
                               atol=1e-12)


def test_crawler_score_penalises_heading_error_and_tilt():
    env = tasks.ENVS["crawler"].make("cripple", "normal")
    obs, _ = env.reset(seed=0)
    o = torch.as_tensor(obs).unsqueeze(0).repeat(3, 1)
    n = o.clone()
    n[:, crawler.YAW_RATE] = 0.0
    yaw = torch.tensor([0.0, math.pi / 2, 0.0], dtype=torch.float64)
    n[:, crawler.YAW_SIN], n[:, crawler.YAW_COS] = yaw.sin(), yaw.cos()
    n[:, crawler.UP_Z] = torch.tensor([1.0, 1.0, 0.0], dtype=torch.float64)
    a = torch.zeros(3, 12, dtype=torch.float64)
    gap = env.reward(o, a, n, {}) - env.score(o, a, n, {}, "shaped")
    np.testing.assert_allclose(gap.numpy(), [0.0, crawler.HEADING_WEIGHT, crawler.UPRIGHT_WEIGHT], atol=1e-12)
    # facing the commanded heading costs nothing
    turn = {"heading": math.pi / 2}
    gap = env.reward(o, a, n, turn) - env.score(o, a, n, turn, "shaped")
    assert float(gap[1]) == pytest.approx(0.0, abs=1e-12)


def test_crawler_heading_term_scores_where_the_turn_rate_leads():
    env = tasks.ENVS["crawler"].make("cripple", "normal")
    obs, _ = env.reset(seed=0)
    o = torch.as_tensor(obs).unsqueeze(0).repeat(3, 1)
    n = o.clone()
    yaw = 0.3  # turned left of heading 0, and turning back (ω < 0), holding, or turning further
    n[:, crawler.YAW_SIN], n[:, crawler.YAW_COS], n[:, crawler.UP_Z] = math.sin(yaw), math.cos(yaw), 1.0
    n[:, crawler.YAW_RATE] = torch.tensor([-yaw / crawler.HEADING_LOOKAHEAD, 0.0, 1.0], dtype=torch.float64)
    a = torch.zeros(3, 12, dtype=torch.float64)
    penalty = (env.reward(o, a, n, {}) - env.score(o, a, n, {}, "shaped")).numpy()
    expected = [1.0 - math.cos(y) for y in (0.0, yaw, yaw + crawler.HEADING_LOOKAHEAD)]
    np.testing.assert_allclose(penalty, crawler.HEADING_WEIGHT * np.array(expected), atol=1e-12)


def test_unknown_score_is_a_one_line_error_with_the_choices():
    env = tasks.ENVS["cheetah"].make("malfunction", "normal")
    with pytest.raises(MoleError, match="valid choices: paper, shaped"):
        env.score_fn("posture")
    assert SCORES == ("shaped", "paper")


def test_crawler_servos_track_targets_within_their_force_limit():
    env = tasks.ENVS["crawler"].make("cripple", "normal")
    env.reset(seed=0)
    m, d = env.model, env.data
    action = np.random.default_rng(0).uniform(-1, 1, 12)
    env.step(action)
    for i, name in enumerate(crawler.JOINT_NAMES):
        lo, hi = crawler.joint_range(name)
        assert tuple(m.jnt_range[m.joint(name).id]) == pytest.approx((lo, hi))
        q = d.qpos[m.jnt_qposadr[m.joint(name).id]]
        target = (lo + hi) / 2 + (hi - lo) / 2 * action[i]
        expected = np.clip(crawler.SERVO_KP * (target - q), -crawler.GEAR, crawler.GEAR)
        assert d.actuator_force[i] == pytest.approx(expected, abs=1e-9)
    assert np.abs(d.actuator_force).max() <= crawler.GEAR + 1e-12


def test_crippled_joints_ignore_their_commands_and_hold_their_centre():
    def joints_after(schedule, action):
        env = tasks.ENVS["crawler"].make("cripple", schedule)
        env.reset(seed=0)
        for _ in range(100):
            env.step(action)
        return np.array([env.data.joint(n).qpos[0] for n in crawler.JOINT_NAMES])

    dead = [crawler.JOINT_NAMES.index(j) for j in crawler.CRIPPLED_JOINTS]
    healthy = [i for i in range(12) if i not in dead]
    centre = np.array([sum(crawler.joint_range(n)) / 2 for n in crawler.JOINT_NAMES])
    half = np.array([(crawler.joint_range(n)[1] - crawler.joint_range(n)[0]) / 2 for n in crawler.JOINT_NAMES])
    up, down = joints_after("crippled", np.ones(12)), joints_after("crippled", -np.ones(12))
    # a crippled joint ends where it would under a zero command whatever it is told (it is not limp:
    # it holds against gravity), a healthy one follows its command
    assert np.all(np.abs(up[dead] - down[dead]) < 0.25 * half[dead])
    assert np.all(np.abs(up[dead] - centre[dead]) < 0.3 * half[dead])
    assert np.all(up[healthy] - down[healthy] > 0.5 * half[healthy])
    # on the normal task the same joints follow their commands again
    normal_up, normal_down = joints_after("normal", np.ones(12)), joints_after("normal", -np.ones(12))
    assert np.all(normal_up[dead] - normal_down[dead] > 0.5 * half[dead])


@pytest.mark.parametrize("env_name,family", [("cheetah", "malfunction"), ("crawler", "cripple")])
@pytest.mark.parametrize("control_dt", [0.01, 0.03])
def test_oracle_rollouts_see_what_the_env_steps_to(env_name, family, control_dt):
    """The true-simulator planner scores candidates on exactly the observations env.step gives."""
    schedule = "sign-negative" if env_name == "cheetah" else "crippled"
    env = tasks.ENVS[env_name].make(family, schedule, control_dt=control_dt)
    obs, _ = env.reset(seed=3)
    planner = OraclePlanner(env, PlannerConfig(n_candidates=5, horizon=4), seed=0, score="shaped")
    seen = {}
    real_score = env.score

    def spy(o, a, n, command, score):
        seen["next"], seen["actions"] = n.numpy().copy(), a.numpy().copy()
        return real_score(o, a, n, command, score)

    env.score = spy
    best = planner(obs)
    env.score = real_score
    i = int(np.flatnonzero((seen["actions"][:, 0] == best).all(-1))[0])
    stepped = [env.step(a)[0] for a in seen["actions"][i]]
    np.testing.assert_allclose(seen["next"][i], np.array(stepped), atol=1e-12)


def test_spearman_is_rank_correlation():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    assert _spearman(a, a ** 3) == pytest.approx(1.0)
    assert _spearman(a, -a) == pytest.approx(-1.0)


def test_ranking_correlation_of_a_model_blind_to_actions_is_near_zero():
    env = tasks.ENVS["cheetah"].make("malfunction")
    gen = torch.Generator().manual_seed(0)

    class Blind:  # predictions that ignore the actions: ranks carry no information
        def predict(self, params, s, a):
            return s + 0.01 * torch.randn(s.shape, generator=gen)

    rho = ranking_correlation(env, Blind(), None, n_states=4, n_sequences=64, horizon=3, seed=0)
    assert abs(rho) < 0.3


def test_ranking_from_given_states_scores_those_states():
    from mole_cli.diagnostics.locomotion import held_out_states, state_correlations

    env = tasks.ENVS["cheetah"].make("malfunction")

    class Exact:  # predicts the forward progress the simulator will make, up to a monotone map
        def predict(self, params, s, a):
            return s + a.sum(-1, keepdim=True)

    drawn = state_correlations(env, Exact(), None, n_states=3, n_sequences=32, horizon=3, seed=0)
    given = state_correlations(env, Exact(), None, n_sequences=32, horizon=3, seed=0,
                               states=held_out_states(env, 3, 0))
    assert given == drawn  # the same states give the same per-state correlations
    one = state_correlations(env, Exact(), None, n_sequences=32, horizon=3, seed=0,
                             states=held_out_states(env, 3, 0)[:1])
    assert len(one) == 1 and one[0] == drawn[0]


def test_oracle_episode_is_seeded_and_reports_its_rate():
    a = oracle_episode("cheetah", "malfunction", "normal", steps=4, seed=0, n_candidates=16, horizon=3)
    b = oracle_episode("cheetah", "malfunction", "normal", steps=4, seed=0, n_candidates=16, horizon=3)
    assert a.ret == b.ret and a.speed == b.speed and a.control_dt == 0.01 and a.horizon == 3
    assert 0.0 <= a.upright <= 1.0 and a.on_heading == 1.0


def test_diagnostics_plan_over_the_robots_trial_horizon_unless_told():
    from mole_cli.config import working_horizon

    cheetah = oracle_episode("cheetah", "malfunction", "normal", steps=2, seed=0, n_candidates=8)
    crawler = oracle_episode("crawler", "cripple", "normal", steps=2, seed=0, n_candidates=8)
    assert cheetah.horizon == working_horizon("cheetah") != crawler.horizon == working_horizon("crawler")
    with pytest.raises(MoleError, match="horizon >= 1"):  # 0 is refused, not read as "the default"
        oracle_episode("cheetah", "malfunction", "normal", steps=2, seed=0, n_candidates=8, horizon=0)


def test_ranking_over_gaits_rolls_out_gaits_of_the_robots_family():
    import tasks.crawler as crawler

    env = tasks.ENVS["crawler"].make("cripple")
    seen = []

    class Recorder:
        def predict(self, params, s, a):
            seen.append(a.clone())
            return s

    ranking_correlation(env, Recorder(), None, n_states=2, n_sequences=16, horizon=4, seed=0, sequences="gait")
    actions = torch.stack(seen)  # (states x H, N, 12)
    knees = [crawler.JOINT_NAMES.index(f"{leg}_knee") for leg in crawler.TRIPODS[0]]
    hips = [crawler.JOINT_NAMES.index(f"{leg}_hip") for leg in crawler.TRIPODS[0] if leg.startswith("L")]
    # One tripod's knees share a command, and so do its left hips: true of every gait, of no random sequence.
    assert torch.allclose(actions[..., knees], actions[..., knees[:1]].expand(-1, -1, len(knees)))
    assert torch.allclose(actions[..., hips], actions[..., hips[:1]].expand(-1, -1, len(hips)))
    assert float(actions.abs().max()) <= 1.0


def test_diagnostics_plan_at_precision_auto_like_every_command():
    from typer.testing import CliRunner

    from mole_cli.diagnostics.locomotion import app

    model = Path(__file__).resolve().parents[1] / "mole_cli" / "priors" / "crawler-cripple" / "mbrl.safetensors"
    result = CliRunner().invoke(app, ["model", "--env", "crawler", "--family", "cripple", "--model", str(model),
                                      "--steps", "3", "--seeds", "1", "--candidates", "8", "--precision", "auto"])
    assert result.exit_code == 0, result.output
    assert "| model:mbrl:gait | crawler | cripple | normal | 0 | 3 |" in result.output


def test_ranking_reports_an_interval_over_the_states(tmp_path, monkeypatch):
    import json

    from typer.testing import CliRunner

    import mole_cli.diagnostics.locomotion as loco

    per_state = [0.2, 0.4, 0.6, float("nan")]  # a state whose true progress does not vary has no rank
    monkeypatch.setattr(loco, "state_correlations", lambda *a, **k: list(per_state))
    out = tmp_path / "ranking.json"
    result = CliRunner().invoke(loco.app, ["ranking", "--env", "cheetah", "--family", "malfunction", "--model",
                                           "mole_cli/priors/cheetah-malfunction/mbrl.safetensors",
                                           "--states", "random", "--json", str(out)])
    assert result.exit_code == 0, result.output
    row = json.loads(out.read_text())[0]
    assert row["spearman"] == pytest.approx(0.4)  # the NaN state is left out, not counted as 0
    assert 0.2 <= row["spearman_lo"] < 0.4 < row["spearman_hi"] <= 0.6

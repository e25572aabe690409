"""The gait planner and the crawler's gait family: CEM over a few gait parameters, phase carried."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import tasks
import tasks.crawler as crawler
from mole_cli.errors import MoleError
from mole_cli.planning.gait import GaitPlanner
from mole_cli.planning.planner import make_planner, planner_config
from tasks.crawler_gait import TripodGait


def test_the_tripod_family_without_turn_is_the_reference_gait():
    gait = crawler.CrawlerEnv("cripple").action_family()
    params = torch.tensor([[0.17, 0.8, 0.6, 0.0]])  # 17 control steps a cycle: no step lands on cos = 0
    seq = gait.sequences(params, 0.0, 40)[:, 0].numpy()
    ref = np.stack([crawler.tripod_gait(t, period=17, lift=0.6, swing=0.8) for t in range(40)])
    np.testing.assert_allclose(seq, ref, atol=1e-5)
    # Carrying the phase continues the same gait: from the phase after 7 steps, step 0 is step 7.
    later = gait.sequences(params, 7 * gait.phase_step(params[0]), 5)[:, 0].numpy()
    np.testing.assert_allclose(later, ref[7:12], atol=1e-5)


def test_turn_splits_the_hip_amplitude_between_the_sides():
    gait = crawler.CrawlerEnv("cripple").action_family()
    straight = gait.sequences(torch.tensor([[0.3, 0.4, 1.0, 0.0]]), 0.3, 20)[:, 0]
    turning = gait.sequences(torch.tensor([[0.3, 0.4, 1.0, 0.5]]), 0.3, 20)[:, 0]
    for j, name in enumerate(crawler.JOINT_NAMES):
        factor = 1.0 if name.endswith("knee") else (1.5 if name.startswith("L") else 0.5)
        torch.testing.assert_close(turning[:, j], factor * straight[:, j])


def test_every_gait_of_the_box_is_inside_the_action_box():
    gait = crawler.CrawlerEnv("cripple").action_family()
    g = torch.Generator().manual_seed(0)
    params = gait.low + (gait.high - gait.low) * torch.rand(500, 4, generator=g)
    seq = gait.sequences(params, 1.0, 30)
    assert seq.shape == (30, 500, crawler.N_JOINTS)
    assert float(seq.abs().max()) <= 1.0


class LineFamily:
    """Constant actions equal to the parameters; the phase advances by the first parameter."""

    names = ("a", "b")
    low = torch.tensor([-1.0, -1.0])
    high = torch.tensor([1.0, 1.0])

    def sequences(self, params, phase, horizon):
        return params.expand(horizon, -1, -1).clone()

    def phase_step(self, params):
        return float(params[0]) + 2.0


def test_the_gait_planner_finds_what_its_evaluator_rewards_and_carries_the_phase():
    target = torch.tensor([0.3, -0.6])
    cfg = planner_config("gait", horizon=4)
    planner = make_planner(cfg, -torch.ones(2), torch.ones(2), seed=3, family=LineFamily())
    assert isinstance(planner, GaitPlanner) and cfg.budget <= 1000 * 10

    def evaluate(actions):  # (H, N, A) -> (N,): best at the target
        return -((actions - target) ** 2).sum(dim=(0, 2))

    phase = 0.0
    for _ in range(3):
        result = planner.plan_with(evaluate)
        phase = math.fmod(phase + float(planner.params[0]) + 2.0, 2 * math.pi)
        assert planner.phase == pytest.approx(phase)
    torch.testing.assert_close(result.action, target, atol=0.05, rtol=0)
    # Seeded: the same seed makes the same choice.
    again = make_planner(cfg, -torch.ones(2), torch.ones(2), seed=3, family=LineFamily())
    torch.testing.assert_close(again.plan_with(evaluate).action, make_planner(
        cfg, -torch.ones(2), torch.ones(2), seed=3, family=LineFamily()).plan_with(evaluate).action)


def test_the_gait_planner_needs_a_family_and_only_the_crawler_has_one():
    with pytest.raises(MoleError, match="needs a task with a gait family"):
        make_planner(planner_config("gait"), -torch.ones(2), torch.ones(2), family=None)
    assert tasks.ENVS["cheetah"].make("malfunction").action_family() is None
    assert isinstance(tasks.ENVS["crawler"].make("cripple").action_family(), TripodGait)


def test_a_model_agent_executes_the_first_step_of_the_gait_it_chose():
    from mole_cli.io.checkpoint import load_model
    from mole_cli.planning.agent import make_agent
    from mole_cli.stages.models import shipped_model

    env = tasks.ENVS["crawler"].make("cripple", "normal", max_steps=30)
    params, model, _ = load_model(shipped_model("crawler", "cripple", "mbrl"))
    agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                       planner=planner_config("gait", n_candidates=30, iterations=2), family=env.action_family())
    obs, _ = env.reset(seed=0)
    family = env.action_family()
    for _ in range(5):
        phase = agent.planner.phase
        action = agent.act(obs, env.score_fn()).action
        chosen = agent.planner.params
        expected = family.sequences(chosen[None], phase, 1)[0, 0]
        np.testing.assert_allclose(action, expected.numpy(), atol=1e-6)
        next_obs, *_ = env.step(action)
        agent.observe(obs, action, next_obs)
        obs = next_obs


def test_the_crawler_plans_over_its_gait_in_the_working_presets_and_the_paper_preset_stays_literal():
    from mole_cli.config import DEFAULT_PLANNER, meta_train_config, trial_config

    def trial(env, family, preset, **given):
        return trial_config(env=env, family=family, schedule="normal", method="mbrl", seed=0, preset=preset,
                            steps=10, prior="p", plain="m", **given).planner

    for preset in ("full", "default", "test"):
        assert trial("crawler", "cripple", preset) == "gait"
        assert meta_train_config("crawler", "cripple", preset).planner == "gait"
        assert trial("cheetah", "malfunction", preset) == DEFAULT_PLANNER
    assert trial("crawler", "cripple", "paper") == "rs"
    assert meta_train_config("crawler", "cripple", "paper").planner == "rs"
    assert trial("crawler", "cripple", "full", planner="cem") == "cem"  # asked for: kept


def test_the_cheetah_plans_over_its_own_horizon_in_the_working_trial_presets_only():
    from mole_cli.config import meta_train_config, trial_config, working_horizon
    from mole_cli.planning.planner import PlannerConfig

    def horizon(env, family, preset, **given):
        return trial_config(env=env, family=family, schedule="normal", method="mbrl", seed=0, preset=preset,
                            steps=10, prior="p", plain="m", **given).horizon

    assert PlannerConfig.horizon == 10 and working_horizon("crawler") == 10 and working_horizon("cheetah") == 5
    for preset in ("full", "default"):
        assert horizon("cheetah", "malfunction", preset) == horizon("cheetah", "slopes", preset) == 5
        assert horizon("crawler", "cripple", preset) == 10
        # The loop's on-policy collection keeps the paper's horizon: the shipped priors collected with it.
        assert meta_train_config("cheetah", "malfunction", preset).horizon == 10
    assert horizon("cheetah", "malfunction", "paper") == 10  # the paper's table, literally
    assert horizon("cheetah", "malfunction", "full", horizon=10) == 10  # asked for: kept

"""The six-legged crawler and its cripple family: every schedule runs, seeds reproduce, crippled
joints get no torque and are drawn red, schedules switch on time, the reference gait walks, and
the heading reward reduces to the forward reward at heading 0."""

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

import gymnasium
import numpy as np
import pytest
import torch

import tasks.crawler as crawler
from tasks.base import forward_reward

SCHEDULES = sorted(crawler.SPEC.schedules)
UP_Z = crawler.OBS_NAMES.index("up_z")
CRIPPLED_IDS = [crawler.JOINT_NAMES.index(n) for n in crawler.CRIPPLED_JOINTS]


def make(schedule="normal", **kwargs):
    return crawler.CrawlerEnv(schedule=schedule, **kwargs)


def rollout(env, seed, steps, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    rows, rewards, tasks_ = [obs], [], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.0, 1.0, size=12))
        rows.append(obs)
        rewards.append(reward)
        tasks_.append(info["task"])
    return np.array(rows), np.array(rewards), tasks_, truncated


def red_geoms(env) -> set[str]:
    m = env.model
    red = np.all(np.isclose(m.geom_rgba, crawler.CRIPPLED_RGBA), axis=1)
    return {m.body(m.geom_bodyid[g]).name for g in np.flatnonzero(red)}


def test_observation_names_and_spaces():
    env = make()
    assert len(crawler.OBS_NAMES) == 50 == env.observation_space.shape[0]
    assert len(set(crawler.OBS_NAMES)) == 50
    assert env.action_space.shape == (12,) and env.model.nu == 12
    assert set(env.position_columns) <= set(env.obs_names)
    assert env.dt == crawler.CONTROL_DT == pytest.approx(env.frame_skip * env.model.opt.timestep)


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_random_rollout_finite_and_upright(schedule):
    env = make(schedule)
    assert env.max_steps == 2000
    obs, rewards, _, truncated = rollout(env, seed=1, steps=2000)
    assert obs.shape == (2001, 50)
    assert all(env.observation_space.contains(o) for o in obs[::100])
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()
    assert obs[:, UP_Z].min() > 0.0, "random actions flipped the crawler"
    assert truncated


def test_gymnasium_make():
    env = gymnasium.make("mole/crawler-cripple-v0", schedule="alternate500")
    obs, info = env.reset(seed=0)
    assert obs.shape == (50,) and info["task"] == "normal"
    assert info["command"] == {"heading": 0.0}
    env.step(env.action_space.sample())
    env.close()


def test_same_seed_same_trajectory():
    a = rollout(make("alternate100"), seed=3, steps=300)
    b = rollout(make("alternate100"), seed=3, steps=300)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_different_seeds_different_initial_states():
    env = make()
    starts = [env.reset(seed=s)[0] for s in range(4)]
    for i in range(4):
        for j in range(i):
            assert not np.allclose(starts[i], starts[j])
    # ... and the start is standing: torso upright, lowest foot near the floor
    assert all(s[UP_Z] > 0.99 for s in starts)


def test_starts_standing_on_the_floor():
    env = make()
    env.reset(seed=0)
    legs = [g for geoms in env._joint_geoms for g in geoms]
    assert min(env._lowest_point(g) for g in legs) == pytest.approx(0.0, abs=0.04)
    rows, *_ = rollout(env, seed=0, steps=20)  # settles, does not fall through or bounce away
    assert 0.15 < rows[-1, crawler.OBS_NAMES.index("root_z")] < 0.3


def test_no_constant_observation_column():
    obs, *_ = rollout(make("alternate100"), seed=0, steps=400)
    std = obs.std(axis=0)
    constant = [n for n, s in zip(crawler.OBS_NAMES, std) if s < 1e-6]
    assert not constant, f"constant columns: {constant}"


def test_crippled_geoms_are_red_and_restored():
    env = make("alternate100")
    env.reset(seed=0)
    assert red_geoms(env) == set()
    for _ in range(101):
        _, _, _, _, info = env.step(np.zeros(12))
    assert info["task"] == "crippled"
    assert red_geoms(env) == {"RM_thigh", "RM_shin", "LR_thigh"}
    for _ in range(100):
        _, _, _, _, info = env.step(np.zeros(12))
    assert info["task"] == "normal"
    assert red_geoms(env) == set()
    np.testing.assert_array_equal(env.model.geom_rgba, env._rgba)


def test_schedule_switches_on_the_step_it_says():
    env = make("alternate500")
    env.reset(seed=0)
    seen = [env.step(np.zeros(12))[4]["task"] for _ in range(1001)]
    assert seen[499] == "normal" and seen[500] == "crippled"
    assert seen[999] == "crippled" and seen[1000] == "normal"
    assert seen.count("crippled") == 500


def test_walk_turn_cripple_commands():
    env = make("walk-turn-cripple")
    env.reset(seed=0)
    headings = [env.step(np.zeros(12))[4]["command"]["heading"] for _ in range(1001)]
    assert headings[499] == 0.0 and headings[500] == pytest.approx(math.pi / 2)
    assert headings[1000] == 0.0


def test_training_distribution_cripples_random_joints():
    fam = crawler.SPEC.family("cripple")
    masks = [fam.sample_train(np.random.default_rng(s)).segments[0].task.perturbation["joint_mask"]
             for s in range(200)]
    counts = [int((m == 0).sum()) for m in masks]
    assert set(counts) == set(range(crawler.MAX_TRAIN_CRIPPLED + 1))
    assert all(set(np.unique(m)) <= {0.0, 1.0} for m in masks)
    assert (np.array(masks) == 0).any(axis=0).all(), "every joint gets crippled sometimes"
    again = fam.sample_train(np.random.default_rng(7)).segments[0].task.perturbation["joint_mask"]
    np.testing.assert_array_equal(again, masks[7])
    env = make(None)  # no fixed schedule: a training task per reset
    env.reset(seed=5)
    assert env.task.name == "train"
    assert red_geoms(env) == {env.model.body(b).name for j in np.flatnonzero(env._mask == 0)
                              for b in env.model.geom_bodyid[env._joint_geoms[j]]}


@pytest.mark.parametrize("seed", [0, 1])
def test_tripod_gait_walks_forward(seed):
    env = make("normal")
    env.reset(seed=seed)
    x0 = env.forward_position()
    for t in range(200):
        obs, *_ = env.step(crawler.tripod_gait(t))
    speed = (env.forward_position() - x0) / (200 * env.dt)
    assert speed > 0.1, f"gait speed {speed:.3f} m/s"
    assert obs[UP_Z] > 0.5


def test_heading_reward_forward_at_zero_and_y_at_half_pi():
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(4, 7, 50, generator=g, dtype=torch.float64)
    nxt = torch.randn(4, 7, 50, generator=g, dtype=torch.float64)
    act = torch.rand(4, 7, 12, generator=g, dtype=torch.float64) * 2 - 1
    env = make()
    plain = forward_reward(obs, act, nxt, x_col=crawler.COM_X, dt=crawler.CONTROL_DT,
                           ctrl_cost=crawler.CTRL_COST)
    assert plain.shape == (4, 7)
    assert torch.equal(env.reward(obs, act, nxt, {"heading": 0.0}), plain)
    assert torch.equal(env.reward(obs, act, nxt, {}), plain)
    # heading +π/2: only motion along +y counts
    zero_a = torch.zeros(12, dtype=torch.float64)
    start = torch.zeros(50, dtype=torch.float64)
    along_y, along_x = start.clone(), start.clone()
    along_y[crawler.COM_Y] = 0.1
    along_x[crawler.COM_X] = 0.1
    turn = {"heading": math.pi / 2}
    speed_y = 0.1 / crawler.CONTROL_DT
    assert float(env.reward(start, zero_a, along_y, turn)) == pytest.approx(speed_y)
    assert float(env.reward(start, zero_a, along_x, turn)) == pytest.approx(0.0, abs=1e-12)
    assert float(env.reward(start, zero_a, along_y, {})) == 0.0
    full = torch.ones(12, dtype=torch.float64)
    assert float(env.reward(start, full, start, turn)) == pytest.approx(-12 * crawler.CTRL_COST)


def test_step_reward_matches_com_progress_on_turn():
    env = make("turn")
    obs, _ = env.reset(seed=0)
    action = crawler.tripod_gait(0)
    nxt, reward, _, _, info = env.step(action)
    assert info["command"]["heading"] == pytest.approx(math.pi / 2)
    dy = nxt[crawler.COM_Y] - obs[crawler.COM_Y]
    expected = dy / env.dt - crawler.CTRL_COST * float(action @ action)
    assert reward == pytest.approx(expected, abs=1e-9)


def test_render_shows_red_legs_only_when_crippled():
    pytest.importorskip("mujoco")
    try:
        env = make("alternate100", render_mode="rgb_array")
        env.reset(seed=0)
        normal = env.render()
    except Exception as err:  # no GL context on this machine
        pytest.skip(f"rendering unavailable: {err}")

    def red_pixels(img):
        r, g, b = (img[..., i].astype(int) for i in range(3))
        return int(((r > 150) & (g < 60) & (b < 60)).sum())

    assert normal.shape == (240, 320, 3) and normal.dtype == np.uint8
    for _ in range(101):
        env.step(np.zeros(12))
    crippled = env.render()
    env.close()
    assert red_pixels(normal) == 0
    assert red_pixels(crippled) > 100


def test_upright_follows_the_torso_up_axis():
    obs = np.zeros((3, 50))
    obs[:, UP_Z] = [1.0, 0.1, -0.2]
    assert crawler.CrawlerEnv.upright(obs).tolist() == [True, True, False]
    env = make()
    first, _ = env.reset(seed=0)
    assert crawler.CrawlerEnv.upright(first)


def test_ctrl_passes_servo_targets_on_a_batch_and_centres_crippled_joints():
    env = make("crippled")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (4, 3, 12))
    ctrl = env.ctrl(actions)
    dead = np.flatnonzero(crawler.joint_mask(crawler.CRIPPLED_JOINTS) == 0)
    assert len(dead) == len(crawler.CRIPPLED_JOINTS)
    assert np.all(ctrl[..., dead] == 0.0)  # a crippled joint's target is its centre, whatever was commanded
    assert np.array_equal(np.delete(ctrl, dead, axis=-1), np.delete(actions, dead, axis=-1))
    assert np.all(env.model.actuator_gear[:, 0] == 1)
    env.step(actions[0, 0])
    assert np.array_equal(env.data.ctrl, ctrl[0, 0])

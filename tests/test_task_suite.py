"""dm_control-style suite test over every registered env, family and schedule."""

import gymnasium
import numpy as np
import pytest

import tasks

CASES = [(env, name) for env, spec in tasks.ENVS.items() for name in spec.schedules]
FAMILIES = [(env, fam) for env, spec in tasks.ENVS.items() for fam in spec.families]


def rollout(env, seed, steps, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    observations, rewards, labels = [obs], [], [info["task"]]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0 + rng.uniform(
            env.action_space.low, env.action_space.high))
        observations.append(obs)
        rewards.append(reward)
        labels.append(info["task"])
        assert not terminated
    return np.array(observations), np.array(rewards), labels


@pytest.mark.parametrize("env_name, schedule", CASES)
def test_random_policy_full_schedule_is_finite(env_name, schedule):
    spec = tasks.ENVS[env_name]
    env = spec.make(spec.schedule_family(schedule), schedule)
    steps = min(env.max_steps, 2000)
    obs, rewards, _ = rollout(env, seed=0, steps=steps)
    assert obs.shape == (steps + 1,) + env.observation_space.shape
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()
    assert env.action_space.shape[0] >= 1
    assert len(env.obs_names) == env.observation_space.shape[0]
    assert set(env.position_columns) <= set(env.obs_names)


@pytest.mark.parametrize("env_name, family", FAMILIES)
def test_gymnasium_make_and_same_seed_same_trajectory(env_name, family):
    a = gymnasium.make(f"mole/{env_name}-{family}-v0")
    b = gymnasium.make(f"mole/{env_name}-{family}-v0")
    oa, ra, la = rollout(a, seed=7, steps=100)
    ob, rb, lb = rollout(b, seed=7, steps=100)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    assert la == lb


@pytest.mark.parametrize("env_name, family", FAMILIES)
def test_initial_states_are_randomised(env_name, family):
    env = tasks.ENVS[env_name].make(family)
    starts = np.array([env.reset(seed=s)[0] for s in range(5)])
    assert (starts.std(axis=0) > 0).sum() >= starts.shape[1] // 2


@pytest.mark.parametrize("env_name, family", FAMILIES)
def test_no_constant_observation_column(env_name, family):
    env = tasks.ENVS[env_name].make(family)
    obs, _, _ = rollout(env, seed=3, steps=300)
    constant = [n for n, s in zip(env.obs_names, obs.std(axis=0)) if s < 1e-9]
    # Only the columns the env declares constant by construction may be (and must be) constant.
    assert constant == list(env.constant_columns), f"constant columns: {constant}"


@pytest.mark.parametrize("env_name, family", FAMILIES)
def test_training_tasks_differ_between_resets(env_name, family):
    env = tasks.ENVS[env_name].make(family)
    seen = set()
    for s in range(6):
        env.reset(seed=s)
        seg = env.schedule.segments[0].task
        seen.add(tuple(np.round(np.concatenate([np.ravel(v) for v in seg.perturbation.values()]), 6)))
    assert len(seen) > 1


def test_reward_is_batched_and_matches_the_step_reward():
    import torch

    env = tasks.ENVS["point"].make("switch", "normal")
    obs, _ = env.reset(seed=0)
    action = np.array([0.5, -0.2])
    nxt, r, *_ = env.step(action)
    batch = env.reward(torch.tensor(np.array([obs, obs])), torch.tensor(np.array([action, action])),
                       torch.tensor(np.array([nxt, nxt])), {})
    assert batch.shape == (2,)
    np.testing.assert_allclose(batch.numpy(), [r, r])


def test_point_reversed_actuation_moves_the_other_way():
    fwd = tasks.ENVS["point"].make("switch", "normal")
    rev = tasks.ENVS["point"].make("switch", "reversed")
    fwd.reset(seed=0)
    rev.reset(seed=0)
    for _ in range(5):
        of, *_ = fwd.step(np.array([1.0, 0.0]))
        orv, *_ = rev.step(np.array([1.0, 0.0]))
    assert of[2] > 0.5 and orv[2] < -0.5


def test_every_env_names_its_paper_schedules_among_its_schedules():
    import tasks

    for name, spec in tasks.ENVS.items():
        assert spec.paper_schedules, name
        assert set(spec.paper_schedules) <= set(spec.schedules), name

"""The half-cheetah task suite: both families, every preset schedule, the terrain and the malfunctions."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first mujoco import

import gymnasium
import mujoco
import numpy as np
import pytest
import torch

import tasks.cheetah as cheetah
from mole_cli.errors import MoleError
from tasks import terrain
from tasks.cheetah import CheetahEnv

SCHEDULES = [(fam, name) for name, (fam, _) in cheetah.SPEC.schedules.items()]
FAMILIES = list(cheetah.SPEC.families)
STEPS = 2000


def _rollout(env, n, seed=0, action_seed=0):
    obs, info = env.reset(seed=seed)
    actions = np.random.default_rng(action_seed).uniform(-1.0, 1.0, (n, 6))
    observations, rewards, infos = [obs], [], [info]
    for a in actions:
        obs, reward, _, _, info = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
    return np.array(observations), np.array(rewards), infos


def _ground(env, x, y=1.0):
    """Height of whatever static geom a downward ray meets at (x, y), off the cheetah's plane y = 0."""
    top = 2 * terrain.HEIGHT_LIMIT
    dist = mujoco.mj_ray(env.model, env.data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]),
                         None, True, -1, np.zeros(1, np.int32))
    assert dist >= 0
    return top - dist


def test_every_preset_is_listed():
    assert set(cheetah.SPEC.families) == {"malfunction", "slopes"}
    names = {n for _, n in SCHEDULES}
    assert {"normal", "sign-negative", "back-leg-reversed", "front-leg-reversed", "random-magnitudes",
            "alternate500", "alternate100", "basin", "hill", "gentle", "steep", "landscape"} <= names


@pytest.mark.parametrize("family,schedule", SCHEDULES + [(f, None) for f in FAMILIES])
def test_spaces_and_finite_over_a_long_random_rollout(family, schedule):
    env = CheetahEnv(family, schedule, max_steps=STEPS)
    obs, rewards, infos = _rollout(env, STEPS)
    assert obs.shape == (STEPS + 1, 21) and len(CheetahEnv.obs_names) == 21
    assert all(env.observation_space.contains(o) for o in obs[::100])
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()
    assert set(CheetahEnv.position_columns) <= set(CheetahEnv.obs_names)
    # forward position is the torso's x (column rootx), before and after each transition
    np.testing.assert_array_equal([i["x"] for i in infos], np.concatenate([obs[:1, 0], obs[:-1, 0]]))
    np.testing.assert_array_equal([i["x_next"] for i in infos[1:]], obs[1:, 0])


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_trajectory_and_other_seed_differs(family):
    # schedule=None: the training distribution is drawn from the env's seeded generator too
    a, ra, ia = _rollout(CheetahEnv(family), 100, seed=7)
    b, rb, ib = _rollout(CheetahEnv(family), 100, seed=7)
    c, _, _ = _rollout(CheetahEnv(family), 100, seed=8)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ra, rb)
    assert [i["task"] for i in ia] == [i["task"] for i in ib]
    assert not np.allclose(a[0], c[0])


@pytest.mark.parametrize("family", FAMILIES)
def test_reset_noise_has_the_reference_scale(family):
    env = CheetahEnv(family, "normal" if family == "malfunction" else "flat")
    first = np.array([env.reset(seed=s)[0] for s in range(300)])
    assert np.std(first[:, :9], axis=0) == pytest.approx(np.full(9, 0.01), rel=0.2)
    assert np.std(first[:, 9:18], axis=0) == pytest.approx(np.full(9, 0.1), rel=0.2)


@pytest.mark.parametrize("family", FAMILIES)
def test_no_constant_observation_column_except_planar_com_y(family):
    obs, _, _ = _rollout(CheetahEnv(family), 300)
    std = obs.std(axis=0)
    assert CheetahEnv.constant_columns == ("com_y",)
    com_y = CheetahEnv.obs_names.index("com_y")
    assert (np.delete(std, com_y) > 1e-3).all(), dict(zip(CheetahEnv.obs_names, std))
    assert np.all(obs[:, com_y] == 0.0)  # the model is planar; kept to match MOLe's 21 columns


def test_control_timestep_and_reward():
    env = CheetahEnv("malfunction", "normal")
    obs, _ = env.reset(seed=0)
    assert env.dt == cheetah.CONTROL_DT == 0.01 and env.frame_skip == 1
    action = np.array([0.5, -0.2, 0.1, 0.3, -0.9, 0.4])
    next_obs, reward, *_ = env.step(action)
    assert env.data.time == pytest.approx(0.01)
    com_x = CheetahEnv.obs_names.index("com_x")
    expected = (next_obs[com_x] - obs[com_x]) / 0.01 - 0.05 * np.sum(action**2)
    assert reward == pytest.approx(expected)
    # batched: the planner scores (candidates, horizon) at once with the same function
    o = torch.as_tensor(np.tile(obs, (4, 3, 1)))
    no = torch.as_tensor(np.tile(next_obs, (4, 3, 1)))
    r = env.reward(o, torch.as_tensor(np.tile(action, (4, 3, 1))), no, {})
    assert r.shape == (4, 3) and torch.allclose(r, torch.full((4, 3), expected, dtype=r.dtype))


@pytest.mark.parametrize("schedule", ["normal", "sign-negative", "back-leg-reversed", "front-leg-reversed"])
def test_reversed_actuator_moves_its_joint_the_other_way(schedule):
    env = CheetahEnv("malfunction", schedule)
    env.reset(seed=3)
    for _ in range(5):  # 0.05 s of physics
        obs, *_ = env.step(np.full(6, 0.6))
    joint_vel = obs[12:18]  # v_bthigh … v_ffoot, same order as the actuators
    scale = cheetah.MALFUNCTIONS[schedule].perturbation["action_scale"]
    assert (np.abs(joint_vel) > 1.0).all()
    np.testing.assert_array_equal(np.sign(joint_vel), np.sign(scale))


def test_random_magnitudes_scale_then_clip():
    scale = cheetah.MALFUNCTIONS["random-magnitudes"].perturbation["action_scale"]
    assert scale.shape == (6,) and ((scale >= 0.05) & (scale <= 2.0)).all() and len(set(scale)) == 6
    assert (scale > 1).any() and (scale < 1).any()  # both clipping and weakening occur
    env = CheetahEnv("malfunction", "random-magnitudes")
    env.reset(seed=0)
    env.step(np.ones(6))
    np.testing.assert_allclose(env.data.ctrl, np.minimum(scale, 1.0))


def test_malfunction_training_alters_one_actuator_per_rollout():
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(200):
        sched = cheetah.MALFUNCTION.sample_train(rng)
        assert sched.axis == "time" and sched.family == "malfunction" and len(sched.segments) == 1
        scale = sched.segments[0].task.perturbation["action_scale"]
        changed = np.flatnonzero(scale != 1.0)
        assert len(changed) == 1
        m = scale[changed[0]]
        assert m == -1.0 or 0.05 <= m <= 2.0
        kinds.add("reversed" if m == -1.0 else "scaled")
    assert kinds == {"reversed", "scaled"}


def test_time_schedule_switches_at_the_step_it_says():
    env = CheetahEnv("malfunction", "alternate500")
    env.reset(seed=0)
    action = np.full(6, 0.3)
    labels, ctrls = [], []
    for _ in range(env.max_steps):
        *_, trunc, info = env.step(action)
        labels.append(info["task"])
        ctrls.append(env.data.ctrl.copy())
    assert env.max_steps == 2000 and trunc
    assert labels[499] == "normal" and labels[500] == "sign-negative"
    assert labels[999] == "sign-negative" and labels[1000] == "normal" and labels[1999] == "sign-negative"
    np.testing.assert_allclose(ctrls[499], action)
    np.testing.assert_allclose(ctrls[500], -action)


def _label_at(env, x):
    env.data.qpos[0] = x
    *_, info = env.step(np.zeros(6))
    return info["segment"], info["task"]


def test_spatial_schedule_labels_the_segment_by_x():
    env = CheetahEnv("slopes", "flat:10,basin:6,flat:14,steep:18")
    env.reset(seed=0)
    assert _label_at(env, 5.0) == (0, "flat")
    assert _label_at(env, 13.0) == (1, "basin")
    assert _label_at(env, 17.0) == (2, "flat")
    assert _label_at(env, 40.0) == (3, "steep")
    assert _label_at(env, -3.0) == (0, "flat")  # the run-up behind the start line
    assert _label_at(env, 500.0) == (3, "steep")  # past the end the last segment holds


@pytest.mark.parametrize(
    "schedule,x,height",
    [
        ("basin", 10.0, 0.0), ("basin", 11.5, -0.275), ("basin", 13.0, -0.55), ("basin", 33.0, -0.55),
        ("hill", 13.0, 0.6), ("gentle", 19.0, 0.5), ("gentle", 30.0, 1.0),
        ("steep", 19.0, 2.0), ("steep", 30.0, 4.0), ("steep", 43.0, 2.0), ("steep", 52.0, 0.0),
        ("landscape", 28.0, 1.0), ("landscape", 37.0, 3.0), ("landscape", 45.0, 3.6),
        ("basin", 995.0, 0.0), ("gentle:18", 500.0, 1.0), ("steep", -30.0, 0.0),
    ],
)
def test_terrain_height_at_known_x_in_the_simulator(schedule, x, height):
    env = CheetahEnv("slopes", schedule)
    env.reset(seed=0)
    assert env.height_at(x) == pytest.approx(height, abs=1e-9)
    assert _ground(env, x) == pytest.approx(height, abs=1e-4)


@pytest.mark.parametrize("schedule", ["landscape", None])
def test_height_field_matches_the_profile_everywhere(schedule):
    env = CheetahEnv("slopes", schedule)
    env.reset(seed=5)
    xs = terrain.sample_xs()
    stored = env.model.hfield_data.reshape(2, -1) * 2 * terrain.HEIGHT_LIMIT - terrain.HEIGHT_LIMIT
    np.testing.assert_allclose(stored, np.tile(env.height_at(xs), (2, 1)), atol=1e-5)
    for x in np.random.default_rng(0).uniform(-10.0, 300.0, 50):  # between samples: linear interpolation
        assert _ground(env, x) == pytest.approx(float(env.height_at(x)), abs=5e-3)


def test_pieces_join_continuously():
    sched = cheetah.SPEC.schedule("landscape")
    starts = np.array(sched.boundaries()[1:])
    before = terrain.terrain_height(sched, starts - 1e-9)
    after = terrain.terrain_height(sched, starts + 1e-9)
    np.testing.assert_allclose(before, after, atol=1e-6)
    heights = terrain.terrain_height(sched, terrain.sample_xs())
    assert heights.max() > 3.0 and heights.min() < -0.5 and abs(heights[-1]) < 1e-9  # up, down, back


def test_cheetah_stands_on_the_field():
    """It settles at the same height above a 4 m plateau as above flat ground: contacts work."""
    heights = []
    for schedule, x, ground in [("flat", 30.0, 0.0), ("steep", 30.0, 4.0)]:
        env = CheetahEnv("slopes", schedule)
        env.reset(seed=0)
        env.data.qpos[0], env.data.qpos[1] = x, ground + 0.1  # rootz is relative to the start height
        for _ in range(60):
            obs, *_ = env.step(np.zeros(6))
        heights.append(obs[CheetahEnv.obs_names.index("com_z")] - ground)
    assert heights[0] == pytest.approx(heights[1], abs=0.02)
    assert 0.2 < heights[0] < 1.0


def test_terrain_beyond_the_field_range_is_refused():
    with pytest.raises(MoleError, match="±25"):
        CheetahEnv("slopes", "steep:200").reset(seed=0)


def test_training_terrain_is_gentle_bounded_and_seeded():
    sched = terrain.FAMILY.sample_train(np.random.default_rng(0))
    assert sched.axis == "x" and sched.family == "slopes"
    ramps = [s for s in sched.segments if s.task.name == "train-ramp"]
    slopes = np.array([float(s.task.perturbation["slope"]) for s in ramps])
    assert sched.segments[0].task.name == "train-ramp"  # ramps from the start line on
    assert len(ramps) >= 100 and (np.abs(slopes) >= 0.02).all() and (np.abs(slopes) <= 0.08).all()
    assert (slopes > 0).any() and (slopes < 0).any()
    heights = terrain.terrain_height(sched, terrain.sample_xs())
    assert np.abs(heights).max() <= 1.0 + 1e-9 and np.ptp(heights) > 0.5
    env = CheetahEnv("slopes")
    env.reset(seed=1)
    field_1 = env.model.hfield_data.copy()
    env.reset(seed=2)
    assert not np.array_equal(field_1, env.model.hfield_data)  # a new field per rollout
    env.reset(seed=1)
    np.testing.assert_array_equal(field_1, env.model.hfield_data)


def test_steep_training_set_reaches_the_test_gradients_and_paper_stays_the_default():
    import tasks
    from tasks.errors import MoleError

    steepest_test = max(terrain.HILL_HEIGHT * np.pi / 6, terrain.BASIN_DEPTH * np.pi / 6, terrain.STEEP_SLOPE)
    env = tasks.ENVS["cheetah"].make("slopes", train_set="steep")
    assert env.train_set == "steep"
    env.reset(seed=0)
    slopes = np.abs([float(s.task.perturbation["slope"]) for s in env.schedule.segments])
    assert slopes.max() > steepest_test > terrain.TRAIN_SLOPE_RANGE[1]  # the test gradients lie inside
    assert slopes.max() <= terrain.STEEP_TRAIN_SLOPE_RANGE[1] and slopes.min() >= terrain.STEEP_TRAIN_SLOPE_RANGE[0]
    heights = terrain.terrain_height(env.schedule, terrain.sample_xs())
    assert np.abs(heights).max() <= terrain.TRAIN_MAX_HEIGHT + 1e-9
    default = tasks.ENVS["cheetah"].make("slopes")
    default.reset(seed=0)
    assert default.train_set == "paper"
    assert default.schedule == terrain.sample_train(np.random.default_rng(default.np_random_seed))
    with pytest.raises(MoleError, match=r"unknown training set 'steep' for family 'malfunction'; valid choices: paper"):
        tasks.ENVS["cheetah"].make("malfunction", train_set="steep")


def test_ground_heights_are_measured_from_the_terrain_under_the_torso():
    import tasks
    from tasks.errors import MoleError

    names = list(CheetahEnv.obs_names)
    z_cols = [names.index("rootz"), names.index("com_z")]
    world = tasks.ENVS["cheetah"].make("slopes", "gentle")
    ground = tasks.ENVS["cheetah"].make("slopes", "gentle", heights="ground")
    assert (world.heights, ground.heights) == ("world", "ground")
    for env in (world, ground):
        env.reset(seed=0)
        env.data.qpos[0] = 20.0  # on the ramp, past its foot at 10 m
        env.step(np.zeros(6))
    w, g = world._obs, ground._obs
    rise = float(world.height_at(w[0]))
    assert rise > 0.5  # ~0.056 per metre for ~10 m
    np.testing.assert_allclose(g[z_cols], w[z_cols] - rise)
    others = [i for i in range(len(names)) if i not in z_cols]
    np.testing.assert_array_equal(g[others], w[others])
    # A recorded ground-height state is put back where it was (replays, videos).
    replayed = ground.show_state(g)
    np.testing.assert_allclose(replayed, g, atol=1e-9)
    np.testing.assert_allclose(ground.data.qpos, world.data.qpos, atol=1e-9)
    # The oracle's batched observations measure the same way.
    batch = ground.observe_states(ground.data.qpos[None], ground.data.qvel[None], ground.data.sensordata[None])
    np.testing.assert_allclose(batch[0], g, atol=1e-9)
    # On the plane the two are the same.
    flat_w = tasks.ENVS["cheetah"].make("malfunction", "normal")
    flat_g = tasks.ENVS["cheetah"].make("malfunction", "normal", heights="ground")
    ow, _ = flat_w.reset(seed=3)
    og, _ = flat_g.reset(seed=3)
    np.testing.assert_array_equal(ow, og)
    with pytest.raises(MoleError, match=r"unknown height reference 'sky'; valid choices: ground, world"):
        tasks.ENVS["cheetah"].make("slopes", heights="sky")


def test_terrain_trials_observe_heights_above_the_ground_in_the_working_presets_only():
    from mole_cli.config import trial_config

    def heights(family, preset, **given):
        return trial_config(env="cheetah", family=family, schedule="normal", method="mbrl", seed=0, preset=preset,
                            steps=10, prior="p", plain="m", **given).heights

    for preset in ("full", "default", "test"):
        assert heights("slopes", preset) == "ground"
        assert heights("malfunction", preset) is None  # flat ground: the model's (the same numbers either way)
    assert heights("slopes", "paper") is None  # the paper's table: observed as the model was trained
    assert heights("slopes", "full", heights="world") == "world"  # asked for: kept


def test_gymnasium_make_and_family_mismatch():
    env = gymnasium.make("mole/cheetah-malfunction-v0", schedule="alternate500")
    _, info = env.reset(seed=0)
    assert info["task"] == "normal" and env.unwrapped.max_steps == 2000
    env = gymnasium.make("mole/cheetah-slopes-v0", schedule="basin")
    env.reset(seed=0)
    with pytest.raises(MoleError, match="family"):
        CheetahEnv("malfunction", "basin")


@pytest.mark.parametrize("family,schedule", [("malfunction", "normal"), ("slopes", "hill")])
def test_render_rgb_array(family, schedule):
    env = CheetahEnv(family, schedule, render_mode="rgb_array")
    env.reset(seed=0)
    try:
        frame = env.render()
    except mujoco.FatalError as err:  # no EGL on this machine
        pytest.skip(f"no headless OpenGL: {err}")
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    # the tracking camera sees the cheetah and the floor, not just the sky
    assert frame[120:].std() > 20
    env.data.qpos[0] = 5.0
    env.step(np.zeros(6))
    assert env.render().shape == (240, 320, 3)
    env.close()


def test_upright_is_torso_pitch_within_90_degrees_of_level():
    env = CheetahEnv("malfunction", "normal", max_steps=10)
    obs, _ = env.reset(seed=0)
    assert CheetahEnv.upright(obs)
    rooty = CheetahEnv.obs_names.index("rooty")
    env.data.qpos[rooty] = np.pi  # on its back
    mujoco.mj_forward(env.model, env.data)
    flipped = env._observe()
    assert not CheetahEnv.upright(flipped)
    pitches = np.array([0.0, 1.5, 1.7, -1.7, np.pi, 2 * np.pi, 3 * np.pi])
    batch = np.zeros((len(pitches), 21))
    batch[:, rooty] = pitches
    assert CheetahEnv.upright(batch).tolist() == [True, True, False, False, False, True, False]


def test_ctrl_scales_then_clips_a_batch_and_step_applies_it():
    env = CheetahEnv("malfunction", "random-magnitudes")
    env.reset(seed=0)
    scale = cheetah.MALFUNCTIONS["random-magnitudes"].perturbation["action_scale"]
    actions = np.random.default_rng(0).uniform(-1, 1, (4, 3, 6))
    ctrl = env.ctrl(actions)
    assert ctrl.shape == (4, 3, 6) and np.abs(ctrl).max() <= 1.0
    np.testing.assert_allclose(ctrl, np.clip(actions * scale, -1, 1))
    env.step(actions[1, 2])
    np.testing.assert_array_equal(env.data.ctrl, ctrl[1, 2])

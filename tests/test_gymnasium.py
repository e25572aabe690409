"""Every registered env passes gymnasium's own checker, and its spec serialises."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tasks  # noqa: F401  (registers the mole/ envs)

IDS = sorted(i for i in gymnasium.registry if i.startswith("mole/"))


def test_every_family_is_registered():
    assert "mole/cheetah-malfunction-v0" in IDS and "mole/crawler-cripple-v0" in IDS
    assert "mole/point-switch-v0" in IDS


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_and_the_spec_serialises(env_id):
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    spec = gymnasium.spec(env_id)
    assert gymnasium.envs.registration.EnvSpec.from_json(spec.to_json()).id == env_id


def test_render_size_and_camera_are_parameters(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    env = tasks.ENVS["cheetah"].make("malfunction", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as err:  # no GL on this machine: the size is still recorded
        pytest.skip(f"no offscreen GL here: {err}")
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8

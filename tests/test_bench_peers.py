"""bench_peers: torchrl's CEM driving mole's model, as `mole bench`'s peer row (skipped without torchrl)."""

import pytest
import torch

from mole_cli.stages import bench_peers


def test_missing_torchrl_is_a_reason_not_an_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_torchrl(name, *args, **kwargs):
        if name.split(".")[0] in ("torchrl", "tensordict"):
            raise ImportError(name=name.split(".")[0])
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_torchrl)
    reason = bench_peers.torchrl_missing()
    assert reason is not None and "pip install 'mole[peers]'" in reason and "\n" not in reason


def test_torchrl_cem_plans_toward_the_reward_within_bounds():
    pytest.importorskip("torchrl")
    torch.manual_seed(0)
    # next = obs + action; reward = the first coordinate of next: the best action is (high, anything).
    plan = bench_peers.torchrl_cem(lambda o, a: o + a, lambda o, a, nx: nx[:, 0], 2, [-1.0, -1.0], [0.5, 1.0],
                                   horizon=4, candidates=64, iterations=4, elites=8)
    action = plan(torch.zeros(2))
    assert action.shape == (2,)
    assert -1.0 <= float(action[0]) <= 0.5 and -1.0 <= float(action[1]) <= 1.0
    assert float(action[0]) > 0.25

"""Actuator gains: folded exactly into the network, adapted online where the network stays put."""

import numpy as np
import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.action_gain import GAIN, adaptation, fold
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.learning.transitions import Transitions
from mole_cli.online.methods import MethodConfig, OnNetwork, make_method
from mole_cli.planning.agent import make_agent

S, A = 5, 3


def model_and_params(seed=0):
    g = torch.Generator().manual_seed(seed)
    config = ModelConfig(obs_dim=S, action_dim=A, hidden_sizes=(32, 32))
    # A normaliser with non-zero action means: the fold's bias term is what keeps it exact.
    norm = Normaliser(in_mean=torch.randn(S + A, generator=g), in_std=torch.rand(S + A, generator=g) + 0.5,
                      out_mean=torch.randn(S, generator=g) * 0.1, out_std=torch.rand(S, generator=g) + 0.5)
    return DynamicsModel(config, norm), init_params(config, g)


def reversed_plant(model, params, gain, n=200, seed=1):
    """Transitions whose true dynamics are the network fed ``gain ⊙ a``."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, S, generator=g)
    action = torch.rand(n, A, generator=g) * 2 - 1
    with torch.no_grad():
        nxt = model.predict(params, obs, action * gain)
    return Transitions(obs, action, nxt)


def test_folded_network_equals_the_network_fed_the_scaled_action():
    model, params = model_and_params()
    g = torch.Generator().manual_seed(3)
    obs, action = torch.randn(64, S, generator=g), torch.rand(64, A, generator=g) * 2 - 1
    gain = torch.tensor([-1.0, 0.0, 0.4])
    folded = fold(params, gain, model)
    assert set(folded) == set(params)
    want = model.predict(params, obs, action * gain)
    torch.testing.assert_close(model.predict(folded, obs, action), want, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(model.predict(fold(params, torch.ones(A), model), obs, action),
                               model.predict(params, obs, action))


def test_continued_on_gains_recovers_reversed_motors_and_leaves_the_network():
    model, params = model_and_params()
    truth = torch.tensor([-1.0, -1.0, 0.5])
    data = reversed_plant(model, params, truth)
    # A freshly initialised network barely responds to its action, hence the large step.
    adapted = adaptation(model, params, "gains", network_step=0.1, gain_step=100.0)
    assert list(adapted.init) == [GAIN]
    method = OnNetwork(make_method("continued", adapted.loss_fn, adapted.init,
                                   MethodConfig(adapt_lr=adapted.step, online_steps=3)), adapted.to_network)
    k = 32
    for t in range(k, len(data)):
        method.observe(data[t - k:t], data[0:0])
    gain = method.inner.params_for_planning()[GAIN]
    np.testing.assert_allclose(gain.numpy(), truth.numpy(), atol=0.05)
    planned = method.params_for_planning()
    torch.testing.assert_close(planned, fold(params, gain, model))
    assert model.loss(planned, data) < 1e-3 * model.loss(params, data)


def test_both_adapts_the_network_and_the_gains_with_their_own_steps():
    model, params = model_and_params()
    data = reversed_plant(model, params, torch.tensor([-1.0, 1.0, 1.0]))
    adapted = adaptation(model, params, "both", network_step=0.05, gain_step=0.0)
    assert adapted.step[GAIN] == 0.0 and adapted.step["l0.weight"] == 0.05
    method = make_method("kshot", adapted.loss_fn, adapted.init, MethodConfig(adapt_lr=adapted.step))
    method.observe(data[:32], data[0:0])
    after = method.params_for_planning()
    torch.testing.assert_close(after[GAIN], torch.ones(A))  # its step is 0
    assert not torch.equal(after["l0.weight"], params["l0.weight"])


def test_agent_plans_with_plain_network_parameters_under_every_adapt():
    model, params = model_and_params()
    data = reversed_plant(model, params, torch.tensor([-1.0, -1.0, -1.0]), n=40)
    low, high = -np.ones(A), np.ones(A)
    for adapt in ("network", "gains", "both"):
        agent = make_agent(model, params, "mole", low, high, seed=0, k=8, lr=0.01, adapt=adapt, gain_lr=1.0)
        for t in range(len(data)):
            agent.observe(data.obs[t].numpy(), data.action[t].numpy(), data.next_obs[t].numpy())
        planned = agent.method.params_for_planning()
        assert set(planned) == set(params), adapt
        assert {k: v.shape for k, v in planned.items()} == {k: v.shape for k, v in params.items()}
    with pytest.raises(MoleError, match="unknown adapt 'weights'; valid choices: both, gains, network"):
        make_agent(model, params, "kshot", low, high, seed=0, adapt="weights")


def test_trial_records_adapt_and_reruns_it_exactly(tmp_path, capsys):
    import pyarrow.parquet as pq

    from mole_cli.cli import main

    def trial(out, *extra, rerun=False):
        given = [] if rerun else ["--env", "cheetah", "--schedule", "sign-negative", "--method", "continued",
                                  "--steps", "6", "--preset", "test"]
        with pytest.raises(SystemExit) as exit_info:
            main(["trial", *given, "--threads", "1", "--out", str(out), *extra])
        assert exit_info.value.code == 0
        return pq.read_table(out / "steps.parquet", columns=["action", "pred_mse"]).to_pandas()

    gains = trial(tmp_path / "gains", "--adapt", "gains", "--gain-lr", "2")
    cfg = __import__("json").loads((tmp_path / "gains" / "config.json").read_text())
    assert (cfg["adapt"], cfg["gain_lr"]) == ("gains", 2.0)
    again = trial(tmp_path / "again", "--config", str(tmp_path / "gains"), rerun=True)
    assert np.array_equal(np.stack(again["action"]), np.stack(gains["action"]))
    network = trial(tmp_path / "network")
    assert not np.allclose(np.stack(network["pred_mse"])[1:], np.stack(gains["pred_mse"])[1:])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["trial", "--env", "cheetah", "--schedule", "sign-negative", "--adapt", "weights", "--out", str(tmp_path / "x")])
    assert exit_info.value.code == 2 and not (tmp_path / "x").exists()
    assert capsys.readouterr().err.count("\n") == 1

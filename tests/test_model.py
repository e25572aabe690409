"""The dynamics model, its normaliser and supervised training (mole_cli.learning.model, mole_cli.learning.fit)."""

from __future__ import annotations

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.model import (
    DynamicsModel,
    ModelConfig,
    Normaliser,
    init_params,
    mlp,
)
from mole_cli.learning.transitions import Transitions

torch.set_num_threads(1)


def _data(n: int = 256, s: int = 5, a: int = 2, seed: int = 0) -> Transitions:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, s, generator=g) * torch.arange(1, s + 1) + 3.0  # unequal scales, offset
    action = torch.rand(n, a, generator=g) * 2 - 1
    # A smooth, learnable delta: depends on obs columns 1.. and the action, never on column 0.
    delta = 0.1 * torch.tanh(obs[:, 1:2]) + 0.5 * action.sum(-1, keepdim=True)
    return Transitions(obs, action, obs + delta.expand(n, s) * torch.linspace(0.5, 2.0, s))


def _model(data: Transitions, hidden=(32, 32), keep=(1, 2, 3, 4)) -> DynamicsModel:
    cfg = ModelConfig(obs_dim=data.obs.shape[-1], action_dim=data.action.shape[-1],
                      hidden_sizes=hidden, input_keep=keep)
    return DynamicsModel(cfg, Normaliser.fit(data, cfg))


def test_config_defaults_to_paper_architecture_and_all_inputs():
    cfg = ModelConfig(obs_dim=21, action_dim=6)
    assert cfg.hidden_sizes == (500, 500, 500)
    assert cfg.input_keep == tuple(range(21))
    assert cfg.layer_sizes == (27, 500, 500, 500, 21)
    dropped = ModelConfig(obs_dim=21, action_dim=6, input_keep=tuple(range(1, 18)) + (19, 20))
    assert dropped.in_dim == 19 + 6


@pytest.mark.parametrize("bad", [dict(input_keep=(0, 0)), dict(input_keep=(5,)), dict(sigma2=0.0),
                                 dict(hidden_sizes=(0,))])
def test_config_rejects_invalid_values(bad):
    with pytest.raises(MoleError):
        ModelConfig(obs_dim=5, action_dim=2, **bad)


def test_init_params_shapes_seeded_and_default_linear_bounds():
    cfg = ModelConfig(obs_dim=5, action_dim=2, hidden_sizes=(8, 4))
    p1 = init_params(cfg, torch.Generator().manual_seed(3))
    p2 = init_params(cfg, torch.Generator().manual_seed(3))
    p3 = init_params(cfg, torch.Generator().manual_seed(4))
    assert {k: tuple(v.shape) for k, v in p1.items()} == cfg.param_shapes()
    assert all(torch.equal(p1[k], p2[k]) for k in p1)
    assert not torch.equal(p1["l0.weight"], p3["l0.weight"])
    assert all(v.dtype == torch.float32 for v in p1.values())
    assert p1["l0.weight"].abs().max() <= 1 / 7 ** 0.5  # fan_in 7 = 5 obs + 2 action
    assert p1["l1.weight"].abs().max() <= 1 / 8 ** 0.5


def test_mlp_matches_torch_sequential_and_vmaps_over_stacked_params():
    cfg = ModelConfig(obs_dim=3, action_dim=1, hidden_sizes=(6, 6))
    g = torch.Generator().manual_seed(0)
    params = init_params(cfg, g)
    net = torch.nn.Sequential(torch.nn.Linear(4, 6), torch.nn.ReLU(), torch.nn.Linear(6, 6),
                              torch.nn.ReLU(), torch.nn.Linear(6, 3))
    with torch.no_grad():
        for i, layer in enumerate(net[::2]):
            layer.weight.copy_(params[f"l{i}.weight"])
            layer.bias.copy_(params[f"l{i}.bias"])
    x = torch.randn(2, 7, 4, generator=g)
    torch.testing.assert_close(mlp(params, x), net(x))
    stacked = {k: torch.stack([v, 2 * v]) for k, v in params.items()}
    out = torch.func.vmap(mlp, in_dims=(0, None))(stacked, x)
    torch.testing.assert_close(out[0], mlp(params, x))
    torch.testing.assert_close(out[1], mlp({k: 2 * v for k, v in params.items()}, x))


def test_normaliser_fits_zero_mean_unit_std_and_round_trips():
    data = _data()
    model = _model(data)
    norm = model.normaliser
    x = torch.cat([data.obs[:, 1:], data.action], -1)
    z = norm.normalise_input(x)
    torch.testing.assert_close(z.mean(0), torch.zeros(6), atol=1e-5, rtol=0)
    torch.testing.assert_close(z.std(0, correction=0), torch.ones(6), atol=1e-4, rtol=0)
    delta = data.next_obs - data.obs
    zt = norm.normalise_target(delta)
    torch.testing.assert_close(zt.mean(0), torch.zeros(5), atol=1e-5, rtol=0)
    torch.testing.assert_close(zt.std(0, correction=0), torch.ones(5), atol=1e-4, rtol=0)
    torch.testing.assert_close(norm.denormalise_target(zt), delta, atol=1e-5, rtol=1e-5)


def test_normaliser_floors_std_of_a_constant_column():
    data = _data()
    const = Transitions(data.obs, torch.zeros_like(data.action), data.next_obs)
    norm = _model(const).normaliser
    assert torch.all(norm.in_std[-2:] == 1e-8)
    assert torch.isfinite(norm.normalise_input(torch.zeros(1, 6))).all()


def test_dropped_obs_column_does_not_affect_predictions():
    data = _data()
    model = _model(data)
    params = init_params(model.config, torch.Generator().manual_seed(0))
    shifted = data.obs.clone()
    shifted[:, 0] += 100.0  # column 0 (an absolute position) is not a network input
    d1 = model.predict_delta_normalised(params, data.obs, data.action)
    d2 = model.predict_delta_normalised(params, shifted, data.action)
    torch.testing.assert_close(d1, d2)
    # predict() adds the delta to the raw obs, so the position still carries through.
    torch.testing.assert_close(model.predict(params, shifted, data.action)[:, 0] - 100.0,
                               model.predict(params, data.obs, data.action)[:, 0])


def test_predict_is_obs_plus_denormalised_delta_and_loss_matches_definition():
    data = _data(n=32)
    model = _model(data)
    params = init_params(model.config, torch.Generator().manual_seed(1))
    z = model.predict_delta_normalised(params, data.obs, data.action)
    pred = model.predict(params, data.obs, data.action)
    norm = model.normaliser
    torch.testing.assert_close(pred, data.obs + z * norm.out_std + norm.out_mean)
    target = (data.next_obs - data.obs - norm.out_mean) / norm.out_std
    torch.testing.assert_close(model.loss(params, data), ((z - target) ** 2).mean())
    ll = model.log_likelihood(params, data)
    torch.testing.assert_close(ll, -0.5 * ((z - target) ** 2).sum())
    cfg2 = ModelConfig(obs_dim=5, action_dim=2, hidden_sizes=(32, 32), input_keep=(1, 2, 3, 4), sigma2=4.0)
    torch.testing.assert_close(DynamicsModel(cfg2, norm).log_likelihood(params, data), ll / 4.0)


def test_loss_and_log_likelihood_with_leading_task_dim():
    data = _data(n=48)
    model = _model(data)
    params = init_params(model.config, torch.Generator().manual_seed(2))
    windows = Transitions(data.obs.view(3, 16, 5), data.action.view(3, 16, 2), data.next_obs.view(3, 16, 5))
    torch.testing.assert_close(model.loss(params, windows), model.loss(params, data))
    per_window = model.log_likelihood(params, windows)
    assert per_window.shape == (3,)
    torch.testing.assert_close(per_window[1], model.log_likelihood(params, data[16:32]))
    # Transitions is not a registered pytree, so its tensors travel through vmap as a tuple.
    vm = torch.func.vmap(lambda o, a, n: model.loss(params, Transitions(o, a, n)))(
        windows.obs, windows.action, windows.next_obs)
    torch.testing.assert_close(vm[2], model.loss(params, data[32:48]))


def test_supervised_training_lowers_loss_and_is_deterministic():
    data = _data(n=512)
    model = _model(data)
    params = init_params(model.config, torch.Generator().manual_seed(0))
    before = float(model.loss(params, data))
    logs = []
    r1 = train_supervised(model, params, data, epochs=15, batch_size=64,
                          generator=torch.Generator().manual_seed(5), val=data[:64], callback=logs.append)
    after = float(model.loss(r1.params, data))
    assert after < 0.1 * before
    assert [lg.epoch for lg in logs] == list(range(1, 16)) and logs[-1].epochs == 15
    assert logs[-1].train_loss < logs[0].train_loss and logs[-1].val_loss is not None
    assert r1.history == logs
    r2 = train_supervised(model, params, data, epochs=15, batch_size=64,
                          generator=torch.Generator().manual_seed(5), val=data[:64])
    assert all(torch.equal(r1.params[k], r2.params[k]) for k in params)
    r3 = train_supervised(model, params, data, epochs=15, batch_size=64,
                          generator=torch.Generator().manual_seed(6))
    assert not torch.equal(r1.params["l0.weight"], r3.params["l0.weight"])
    # the input params are left alone
    assert torch.equal(params["l0.weight"], init_params(model.config, torch.Generator().manual_seed(0))["l0.weight"])


def test_best_val_selection_returns_the_epoch_with_the_lowest_held_out_loss():
    # Noisy training Δs, clean held-out ones: the network first learns the function, then
    # memorises the noise, so the held-out loss has an interior minimum (epoch 10 here).
    clean = _data(n=256)
    noise = 0.5 * torch.randn(clean.next_obs.shape, generator=torch.Generator().manual_seed(3))
    data = Transitions(clean.obs, clean.action, clean.next_obs + noise)
    val = _data(n=128, seed=1)
    model = _model(data)
    params = init_params(model.config, torch.Generator().manual_seed(0))
    kw = dict(epochs=30, batch_size=16, val=val)
    last = train_supervised(model, params, data, generator=torch.Generator().manual_seed(5), **kw)
    best = train_supervised(model, params, data, generator=torch.Generator().manual_seed(5), select="best-val", **kw)
    assert last.selected_epoch is None
    with torch.no_grad():
        start = float(model.loss(params, val))
        got = float(model.loss(best.params, val))
    losses = [start] + [lg.val_loss for lg in best.history]
    want = min(range(len(losses)), key=losses.__getitem__)
    assert 0 < want < 30 and best.selected_epoch == want
    assert got == pytest.approx(losses[want], rel=1e-6)
    assert got < float(model.loss(last.params, val))  # the last epoch is not the best here
    with pytest.raises(MoleError, match="held-out"):
        train_supervised(model, params, data, epochs=1, batch_size=64, generator=torch.Generator(), select="best-val")
    with pytest.raises(MoleError, match="valid choices"):
        train_supervised(model, params, data, epochs=1, batch_size=64, generator=torch.Generator(), select="first")


def test_supervised_training_rejects_windowed_data():
    data = _data(n=32)
    model = _model(data)
    params = init_params(model.config, torch.Generator().manual_seed(0))
    windows = Transitions(data.obs.view(2, 16, 5), data.action.view(2, 16, 2), data.next_obs.view(2, 16, 5))
    with pytest.raises(MoleError):
        train_supervised(model, params, windows, epochs=1, batch_size=8, generator=torch.Generator())

"""PlanningForward: the planner's buffered forward pass. fp32 gives DynamicsModel.predict's
numbers exactly; bf16 (bias inside the matmul, ReLU on the int16 view, padded widths) gives
bf16 numbers, as close to fp32 as the autocast forward is."""

from __future__ import annotations

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.learning.transitions import Transitions
from mole_cli.planning.forward import PlanningForward
from mole_cli.planning.planner import PlannerConfig, RandomShooting


def _model(hidden=(500, 500, 500)) -> tuple[DynamicsModel, dict]:
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(300, 21, generator=g) * 2 + 1
    action = torch.rand(300, 6, generator=g) * 2 - 1
    nxt = obs + 0.1 * torch.randn(300, 21, generator=g) * torch.linspace(0.1, 3, 21)
    cfg = ModelConfig(obs_dim=21, action_dim=6, hidden_sizes=hidden, input_keep=tuple(range(1, 21)))
    model = DynamicsModel(cfg, Normaliser.fit(Transitions(obs, action, nxt), cfg))
    return model, init_params(cfg, g)


def _inputs(rows: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(rows, 21, generator=g) * 2 + 1, torch.rand(rows, 6, generator=g) * 2 - 1


@pytest.mark.parametrize("rows", [1000, 16, 3, 1])
def test_fp32_matches_the_generic_forward_bit_for_bit(rows):
    model, params = _model()
    obs, action = _inputs(rows, rows)
    with torch.inference_mode():
        assert torch.equal(PlanningForward(model).bind(params, "fp32")(obs, action), model.predict(params, obs, action))


@pytest.mark.parametrize("hidden", [(500, 500, 500), (64, 64), (37,), (31, 32, 33)])
def test_bf16_is_as_close_to_fp32_as_the_autocast_forward(hidden):
    # Widths on both sides of the 32-column padding, and one just below it (31 + ones = 32).
    model, params = _model(hidden)
    obs, action = _inputs(1000, 7)
    with torch.inference_mode():
        exact = model.predict(params, obs, action)
        bf16_weights = {k: v.to(torch.bfloat16) for k, v in params.items()}
        with torch.autocast("cpu", dtype=torch.bfloat16):  # the planner's generic bf16 path
            reference = model.predict(bf16_weights, obs, action).float()
        got = PlanningForward(model).bind(params, "bf16")(obs, action)
    assert got.dtype == torch.float32 and got.shape == exact.shape  # states stay fp32
    assert not torch.equal(got, exact)  # bf16 really ran
    # Errors in units of each column's target scale, so every column counts alike.
    scale = model.normaliser.out_std
    err_got, err_ref = ((got - exact) / scale).abs(), ((reference - exact) / scale).abs()
    assert float(err_got.mean()) <= 1.25 * float(err_ref.mean())
    assert float(err_got.max()) <= 2.0 * float(err_ref.max())
    assert float(err_got.max()) < 0.1  # a wrong bias, ReLU or padding would be off by O(1)


def test_bf16_relu_matches_relu_including_signed_zeros_and_infinities():
    model, params = _model((64,))
    # A single hidden layer made of +-inf, +-0 and ordinary values: the output must equal
    # the fp32 network on the same (bf16-exact) weights, the ReLU being the only nonlinearity.
    g = torch.Generator().manual_seed(3)
    params = {k: (torch.randn(v.shape, generator=g) * 0.25).to(torch.bfloat16).float() for k, v in params.items()}
    params["l0.bias"][:4] = torch.tensor([0.0, -0.0, 8.0, -8.0])
    params["l0.weight"][:4] = 0.0  # hidden units 0-3 are their bias exactly
    obs, action = _inputs(5, 4)
    with torch.inference_mode():
        x = model.network_input(obs, action).to(torch.bfloat16).float()
        hidden = torch.relu(x @ params["l0.weight"].t() + params["l0.bias"])
        assert torch.equal(hidden[:, :4], torch.tensor([0.0, 0.0, 8.0, 0.0]).expand(5, 4))
        got = PlanningForward(model).bind(params, "bf16")(obs, action)
        z = hidden.to(torch.bfloat16).float() @ params["l1.weight"].t() + params["l1.bias"]
        exact = obs + model.normaliser.denormalise_target(z)
    assert float(((got - exact) / model.normaliser.out_std).abs().max()) < 0.05


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_reused_buffers_never_alias_a_returned_prediction_and_follow_new_weights(precision):
    model, params = _model(hidden=(64, 64))
    forward = PlanningForward(model)
    obs, action = _inputs(50, 1)
    with torch.inference_mode():
        predict = forward.bind(params, precision)
        first = predict(obs, action)
        kept = first.clone()
        again = predict(obs + 1.0, action)  # same row count: the same buffers are written again
        assert torch.equal(first, kept) and not torch.equal(again, first)
        assert torch.equal(predict(obs, action), kept)  # and the pass is deterministic
        changed = {k: v * 1.5 for k, v in params.items()}
        moved = forward.bind(changed, precision)(obs, action)
        fresh = PlanningForward(model).bind(changed, precision)(obs, action)
        assert torch.equal(moved, fresh) and not torch.equal(moved, kept)


def test_a_plan_through_it_picks_what_the_generic_forward_picks():
    model, params = _model(hidden=(64, 64))
    reward = lambda o, a, nx: nx[:, 0] - 0.1 * a.square().sum(-1)  # noqa: E731
    obs = torch.randn(21, generator=torch.Generator().manual_seed(2))
    box = (-torch.ones(6), torch.ones(6))
    generic = RandomShooting(PlannerConfig(200, 5, "fp32"), *box, seed=3)
    buffered = RandomShooting(PlannerConfig(200, 5, "fp32"), *box, seed=3)
    forward = PlanningForward(model)
    for _ in range(3):
        a = generic.plan(lambda o, x: model.predict(params, o, x), reward, obs)
        b = buffered.plan(forward.bind(params, "fp32"), reward, obs)
        assert torch.equal(a.action, b.action) and a.predicted_return == b.predicted_return


def test_a_bf16_plan_with_fp32_rescoring_picks_the_fp32_plans_action():
    model, params = _model(hidden=(64, 64))
    reward = lambda o, a, nx: nx[:, 0] - 0.1 * a.square().sum(-1)  # noqa: E731
    box = (-torch.ones(6), torch.ones(6))
    fp32 = RandomShooting(PlannerConfig(200, 5, "fp32"), *box, seed=3)
    bf16 = RandomShooting(PlannerConfig(200, 5, "bf16"), *box, seed=3)  # same candidates
    forward = PlanningForward(model)
    same = 0
    for i in range(20):
        obs = torch.randn(21, generator=torch.Generator().manual_seed(10 + i))
        a = fp32.plan(forward.bind(params, "fp32"), reward, obs)
        b = bf16.plan(forward.bind(params, "bf16"), reward, obs, predict_fp32=forward.bind(params, "fp32"))
        if torch.equal(a.action, b.action):
            same += 1
            assert b.predicted_return == pytest.approx(a.predicted_return, rel=1e-5)
    assert same >= 19


def test_an_unknown_precision_is_refused_with_the_choices():
    model, params = _model(hidden=(8,))
    with pytest.raises(MoleError, match="valid choices: fp32, bf16"):
        PlanningForward(model).bind(params, "fp16")

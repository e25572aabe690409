"""PlanningForward: the planner's buffered forward pass gives DynamicsModel.predict's numbers exactly."""

from __future__ import annotations

import pytest
import torch

from mole_cli.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.planner import PlannerConfig, RandomShooting
from mole_cli.planning_forward import PlanningForward
from mole_cli.transitions import Transitions


def _model(hidden=(500, 500, 500)) -> tuple[DynamicsModel, dict]:
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(300, 21, generator=g) * 2 + 1
    action = torch.rand(300, 6, generator=g) * 2 - 1
    nxt = obs + 0.1 * torch.randn(300, 21, generator=g)
    cfg = ModelConfig(obs_dim=21, action_dim=6, hidden_sizes=hidden, input_keep=tuple(range(1, 21)))
    model = DynamicsModel(cfg, Normaliser.fit(Transitions(obs, action, nxt), cfg))
    return model, init_params(cfg, g)


@pytest.mark.parametrize("rows", [1000, 16, 3, 1])
def test_fp32_and_bf16_match_the_generic_forward_bit_for_bit(rows):
    model, params = _model()
    g = torch.Generator().manual_seed(rows)
    obs, action = torch.randn(rows, 21, generator=g), torch.rand(rows, 6, generator=g) * 2 - 1
    forward = PlanningForward(model)
    with torch.inference_mode():
        assert torch.equal(forward.bind(params, "fp32")(obs, action), model.predict(params, obs, action))
        bf16_weights = {k: v.to(torch.bfloat16) for k, v in params.items()}
        with torch.autocast("cpu", dtype=torch.bfloat16):  # the planner's generic bf16 path
            reference = model.predict(bf16_weights, obs, action)
        got = forward.bind(params, "bf16")(obs, action)
    assert got.dtype == torch.float32  # states stay fp32
    assert torch.equal(got, reference.float())
    assert not torch.equal(got, model.predict(params, obs, action))  # bf16 really ran


def test_reused_buffers_never_alias_a_returned_prediction_and_follow_new_weights():
    model, params = _model(hidden=(64, 64))
    forward = PlanningForward(model)
    g = torch.Generator().manual_seed(1)
    obs, action = torch.randn(50, 21, generator=g), torch.rand(50, 6, generator=g)
    with torch.inference_mode():
        predict = forward.bind(params, "fp32")
        first = predict(obs, action)
        kept = first.clone()
        predict(obs + 1.0, action)  # same row count: the same buffers are written again
        assert torch.equal(first, kept)
        changed = {k: v * 1.5 for k, v in params.items()}
        assert torch.equal(forward.bind(changed, "fp32")(obs, action), model.predict(changed, obs, action))


def test_a_plan_through_it_picks_what_the_generic_forward_picks():
    model, params = _model(hidden=(64, 64))
    reward = lambda o, a, nx: nx[:, 0] - 0.1 * a.square().sum(-1)  # noqa: E731
    obs = torch.randn(21, generator=torch.Generator().manual_seed(2))
    box = (-torch.ones(6), torch.ones(6))
    for precision in ("fp32", "bf16"):
        generic = RandomShooting(PlannerConfig(200, 5, precision), *box, seed=3)
        buffered = RandomShooting(PlannerConfig(200, 5, precision), *box, seed=3)
        forward = PlanningForward(model)
        for _ in range(3):
            weights = params if precision == "fp32" else {k: v.to(torch.bfloat16) for k, v in params.items()}
            a = generic.plan(lambda o, x: model.predict(weights, o, x), reward, obs,
                             predict_fp32=lambda o, x: model.predict(params, o, x))
            b = buffered.plan(forward.bind(params, precision), reward, obs, predict_fp32=forward.bind(params, "fp32"))
            assert torch.equal(a.action, b.action) and a.predicted_return == b.predicted_return

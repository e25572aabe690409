"""The optimiser of online steps that carry parameters forward: SGD (the paper's) or Adam."""

import pytest
import torch
from test_methods import K, S, loss_fn, stream

from mole_cli.errors import MoleError
from mole_cli.learning.functional import sgd_step, value_and_grads
from mole_cli.learning.online_optimizer import (
    ADAM_LR,
    OnlineOptimizer,
    apply_step,
    init_state,
    parse_optimizer,
)
from mole_cli.online.methods import MethodConfig, make_method
from mole_cli.online.mixture import MixtureConfig, OnlineMixture


def prior():
    return {"w": torch.full((S,), 0.3), "b": torch.zeros(S)}


def grads_of(params, batch):
    return value_and_grads(loss_fn, params, batch)[1]


def torch_adam(batches, lr, steps_per_batch=1):
    """The same updates by torch.optim.Adam (its defaults: betas 0.9, 0.999, eps 1e-8)."""
    leaves = {n: v.clone().requires_grad_(True) for n, v in prior().items()}
    opt = torch.optim.Adam(list(leaves.values()), lr=lr)
    for batch in batches:
        for _ in range(steps_per_batch):
            opt.zero_grad()
            loss_fn(leaves, batch).backward()
            opt.step()
    return {n: v.detach() for n, v in leaves.items()}


def test_settings_parse_and_bad_ones_are_one_line_errors():
    assert parse_optimizer("sgd") == OnlineOptimizer("sgd")
    assert parse_optimizer("adam") == OnlineOptimizer("adam", ADAM_LR)
    assert parse_optimizer("Adam:0.0003") == OnlineOptimizer("adam", 3e-4)
    for bad in ("rmsprop", "sgd:0.1", "adam:", "adam:0", "adam:-1", "adam:nan", "adam:x"):
        with pytest.raises(MoleError) as info:
            parse_optimizer(bad)
        assert "\n" not in str(info.value) and ("valid choices" in str(info.value) or "> 0" in str(info.value))


def test_adam_steps_are_torch_adams_and_the_state_carries_over():
    data = stream()
    batches = [data[t - K:t] for t in range(K, len(data) + 1)]
    opt = parse_optimizer("adam:0.01")
    params, state = prior(), init_state(opt, prior())
    for batch in batches:
        params, state = apply_step(opt, params, grads_of(params, batch), state, sgd_lr=123.0)
    expected = torch_adam(batches, 0.01)
    for n in params:
        torch.testing.assert_close(params[n], expected[n])
    assert state.t == len(batches)
    # a fresh state every step would be a different optimiser (sign-like steps of lr)
    fresh = prior()
    for batch in batches:
        fresh, _ = apply_step(opt, fresh, grads_of(fresh, batch), None, sgd_lr=0.0)
    assert not torch.allclose(fresh["w"], params["w"])


def test_a_weight_scales_adams_step_but_not_its_moments():
    batch = stream()[:K]
    opt = parse_optimizer("adam:0.01")
    grads = grads_of(prior(), batch)
    full, s1 = apply_step(opt, prior(), grads, None, sgd_lr=0.0)
    quarter, s2 = apply_step(opt, prior(), grads, None, sgd_lr=0.0, weight=0.25)
    for n in full:
        torch.testing.assert_close(quarter[n] - prior()[n], 0.25 * (full[n] - prior()[n]))
        assert torch.equal(s1.m[n], s2.m[n]) and torch.equal(s1.v[n], s2.v[n])


def test_sgd_is_the_paper_step():
    batch = stream()[:K]
    new, state = apply_step(parse_optimizer("sgd"), prior(), grads_of(prior(), batch), None, sgd_lr=0.2)
    expected = sgd_step(loss_fn, prior(), batch, 0.2)
    assert state is None and all(torch.equal(new[n], expected[n]) for n in new)


@pytest.mark.parametrize("name", ["continued", "mbrl-online"])
def test_continued_methods_take_adam_steps_with_one_state_over_the_trial(name):
    data = stream()
    method = make_method(name, loss_fn, prior(), MethodConfig(adapt_lr=0.3, online_steps=2, optimizer="adam:0.02"))
    batches = []
    for t in range(K, len(data) + 1):
        method.observe(data[t - K:t], data[max(0, t - 2 * K):t - K])
        batches.append(data[t - K:t])
    expected = torch_adam(batches, 0.02, steps_per_batch=2)
    for n in expected:
        torch.testing.assert_close(method.params_for_planning()[n], expected[n])


def test_kshot_keeps_the_meta_trained_sgd_step():
    data = stream()
    sgd = make_method("kshot", loss_fn, prior(), MethodConfig(adapt_lr=0.3))
    adam = make_method("kshot", loss_fn, prior(), MethodConfig(adapt_lr=0.3, optimizer="adam"))
    for t in range(K, len(data) + 1):
        for m in (sgd, adam):
            m.observe(data[t - K:t], data[t - K:t])
    assert all(torch.equal(sgd.params_for_planning()[n], adam.params_for_planning()[n]) for n in prior())


def test_one_component_mixture_with_adam_is_continued_adam():
    """With one component its posterior is 1, so the M step is a plain Adam step on the newest
    window, with the component's state carried from step to step."""
    data = stream()
    config = MixtureConfig(max_components=1, optimizer="adam:0.02", m_steps=2)
    mix = OnlineMixture(loss_fn, prior(), config)
    batches = []
    for t in range(K, len(data) + 1):
        step = mix.step(data[t - K:t], data[max(0, t - 2 * K):t - K])
        assert step.n_components == 1
        batches.append(data[t - K:t])
    expected = torch_adam(batches, 0.02, steps_per_batch=2)
    for n in expected:
        torch.testing.assert_close(mix.components[0][n], expected[n])


def test_a_new_component_starts_with_a_fresh_adam_state():
    data = stream(n=40)
    mix = OnlineMixture(loss_fn, prior(), MixtureConfig(lr=0.05, likelihood="temperature", temperature=0.02,
                                                        proposal_lr=3.0, optimizer="adam:0.01"))
    created_at = None
    for t in range(K, len(data) + 1):
        step = mix.step(data[t - K:t], data[max(0, t - 2 * K):t - K])
        if step.created and created_at is None:
            created_at = t
            break
    assert created_at is not None and len(mix.states) == mix.n_components == 2
    assert mix.states[1].t <= 1 < mix.states[0].t  # the newcomer has taken at most its first step


def test_the_mixture_setting_parses_and_refuses_bad_values():
    from mole_cli.online.mixture_config import parse_mixture_settings

    assert parse_mixture_settings("optimizer=adam:0.001") == {"optimizer": "adam:0.001"}
    with pytest.raises(MoleError, match="valid choices: sgd, adam"):
        parse_mixture_settings("optimizer=lbfgs")


def test_components_set_from_outside_get_fresh_states_and_step():
    data = stream()
    mix = OnlineMixture(loss_fn, prior(), MixtureConfig(optimizer="adam:0.01", max_components=3))
    mix.set_components([prior(), {n: v + 0.5 for n, v in prior().items()}])
    mix.t = 1
    mix.crp.record(torch.full((2,), 0.5, dtype=torch.float64))
    assert [s.t for s in mix.states] == [0, 0]
    mix.step(data[K:2 * K], data[:K])
    assert len(mix.states) == mix.n_components and max(s.t for s in mix.states) == 1

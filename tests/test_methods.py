"""The five online methods behind one interface (paper Sec. 7, methods (a)-(d) and MOLe)."""

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.functional import sgd_step
from mole_cli.learning.transitions import Transitions
from mole_cli.online.methods import (
    METHOD_MODEL,
    METHODS,
    MethodConfig,
    make_method,
    model_kind,
)
from mole_cli.online.mixture import MixtureConfig

S = 2
K = 4
# Uniform actions in [-1, 1]: E[a²] = 1/3, so a proposal step of 3 roughly lands on the gain.
CONFIG = MethodConfig(mixture=MixtureConfig(lr=0.05, likelihood="temperature", temperature=0.02, proposal_lr=3.0),
                      adapt_lr=0.3)


def loss_fn(params, batch):
    return ((batch.obs + batch.action * params["w"] + params["b"] - batch.next_obs) ** 2).mean()


def stream(n=24, seed=0):
    g = torch.Generator().manual_seed(seed)
    gain = torch.tensor([1.0] * (n // 2) + [-1.0] * (n - n // 2))
    action = torch.rand(n, S, generator=g) * 2 - 1
    obs = torch.randn(n, S, generator=g)
    return Transitions(obs, action, obs + gain[:, None] * action + 0.1)


def prior():
    return {"w": torch.zeros(S), "b": torch.zeros(S)}


def feed(method, data):
    steps = []
    for t in range(1, len(data) + 1):
        steps.append(method.observe(data[max(0, t - K):t], data[max(0, t - 2 * K):max(0, t - K)]))
    return steps


def test_registry_names_and_model_kinds():
    assert sorted(METHODS) == sorted(["mole", "kshot", "continued", "mbrl", "mbrl-online"])
    assert set(METHOD_MODEL) == set(METHODS)
    assert [model_kind(n) for n in ("mole", "kshot", "continued")] == ["prior"] * 3
    assert [model_kind(n) for n in ("mbrl", "mbrl-online")] == ["plain"] * 2
    with pytest.raises(MoleError, match="valid choices: continued, kshot, mbrl, mbrl-online, mole"):
        model_kind("maml")
    with pytest.raises(MoleError, match="unknown method"):
        make_method("grbal", loss_fn, prior())


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_runs_on_a_short_stream(name):
    method = make_method(name, loss_fn, prior(), CONFIG)
    assert method.name == name
    steps = feed(method, stream())
    for s in steps:
        assert float(s.probs.sum()) == pytest.approx(1.0)
        assert len(s.probs) == s.n_components and 0 <= s.active < s.n_components
    params = method.params_for_planning()
    assert set(params) == {"w", "b"} and all(torch.isfinite(v).all() for v in params.values())
    if name != "mole":
        assert all(s.probs.tolist() == [1.0] and s.active == 0 and s.n_components == 1 for s in steps)


def test_kshot_never_carries_parameters_forward():
    data = stream()
    method = make_method("kshot", loss_fn, prior(), CONFIG)
    for t in range(K, len(data) + 1):
        newest = data[t - K:t]
        method.observe(newest, data[max(0, t - 2 * K):t - K])
        expected = sgd_step(loss_fn, prior(), newest, CONFIG.adapt_lr)  # from θ* every time
        for k in expected:
            torch.testing.assert_close(method.params_for_planning()[k], expected[k])


def test_kshot_with_several_steps_takes_them_all_from_the_prior_each_time():
    data = stream()
    config = MethodConfig(mixture=CONFIG.mixture, adapt_lr=0.1, online_steps=3, max_grad_norm=0.5)
    method = make_method("kshot", loss_fn, prior(), config)
    for t in range(K, len(data) + 1):
        newest = data[t - K:t]
        method.observe(newest, newest)
        expected = prior()
        for _ in range(3):  # three clipped steps, each from the last, starting at θ* every time step
            expected = sgd_step(loss_fn, expected, newest, 0.1, max_norm=0.5)
        for k in expected:
            torch.testing.assert_close(method.params_for_planning()[k], expected[k])
    one = sgd_step(loss_fn, prior(), newest, 0.1, max_norm=0.5)
    assert not torch.allclose(method.params_for_planning()["b"], one["b"])


def test_continued_carries_parameters_forward():
    data = stream()
    method = make_method("continued", loss_fn, prior(), CONFIG)
    kshot = make_method("kshot", loss_fn, prior(), CONFIG)
    expected = prior()
    for t in range(K, len(data) + 1):
        newest = data[t - K:t]
        method.observe(newest, newest)
        kshot.observe(newest, newest)
        expected = sgd_step(loss_fn, expected, newest, CONFIG.adapt_lr)
    for k in expected:
        torch.testing.assert_close(method.params_for_planning()[k], expected[k])
    assert not torch.allclose(method.params_for_planning()["b"], kshot.params_for_planning()["b"])


def test_mbrl_is_fixed_and_mbrl_online_moves():
    data = stream()
    fixed = make_method("mbrl", loss_fn, prior(), CONFIG)
    online = make_method("mbrl-online", loss_fn, prior(), CONFIG)
    feed(fixed, data)
    feed(online, data)
    assert all(torch.equal(v, prior()[k]) for k, v in fixed.params_for_planning().items())
    assert not torch.equal(online.params_for_planning()["w"], prior()["w"])


def test_mole_adds_a_component_after_the_switch():
    steps = feed(make_method("mole", loss_fn, prior(), CONFIG), stream(n=40))
    assert any(s.created for s in steps)
    assert steps[-1].n_components >= 2


def test_non_finite_baseline_update_is_rolled_back():
    method = make_method("continued", loss_fn, prior(), MethodConfig(adapt_lr=1e39))
    step = feed(method, stream(n=6))[-1]
    assert step.events and all(torch.equal(v, prior()[k]) for k, v in method.params_for_planning().items())


def test_clip_grads_bounds_the_global_norm_and_leaves_small_gradients_alone():
    from mole_cli.learning.functional import clip_grads

    grads = {"w": torch.tensor([3.0, 0.0]), "b": torch.tensor([0.0, 4.0])}  # global norm 5
    clipped = clip_grads(grads, 1.0)
    norm = torch.sqrt(sum((g ** 2).sum() for g in clipped.values()))
    assert float(norm) == pytest.approx(1.0)
    assert torch.allclose(clipped["w"] / clipped["b"].sum(), grads["w"] / grads["b"].sum())  # direction kept
    assert clip_grads(grads, 10.0) is grads and clip_grads(grads, None) is grads


@pytest.mark.parametrize("name", ["kshot", "continued", "mbrl-online", "mole"])
def test_max_grad_norm_bounds_every_online_step(name):
    data = stream(n=8)
    batch = Transitions(data.obs * 50, data.action, data.next_obs * 50)  # a gradient ~100x the usual one
    start = {"w": torch.zeros(S), "b": torch.ones(S)}
    lr, clip = 0.3, 0.5

    def moved(config):
        method = make_method(name, loss_fn, start, config)
        method.observe(batch, batch)
        new = method.params_for_planning()
        return float(torch.sqrt(sum(((new[k] - start[k]) ** 2).sum() for k in start)))

    mix = dict(lr=lr, proposal_lr=lr, max_components=1)
    free = moved(MethodConfig(mixture=MixtureConfig(**mix), adapt_lr=lr))
    bounded = moved(MethodConfig(mixture=MixtureConfig(**mix, max_grad_norm=clip), adapt_lr=lr, max_grad_norm=clip))
    assert free > 10 * lr * clip  # unclipped, the step is far longer than the clip allows
    assert bounded == pytest.approx(lr * clip, rel=1e-4)  # one step of length exactly lr * clip (P = 1)


def test_max_grad_norm_must_be_positive_or_zero_for_none():
    from mole_cli.learning.functional import clip_grads

    with pytest.raises(MoleError, match="max_grad_norm must be a finite number > 0, or 0 for no clipping"):
        MethodConfig(max_grad_norm=-1.0)
    grads = {"w": torch.tensor([30.0, 40.0])}
    assert clip_grads(grads, 0.0) is grads  # 0: the paper's plain step
    with pytest.raises(MoleError, match="max_grad_norm"):
        MixtureConfig(max_grad_norm=float("inf"))


def test_the_crawler_clips_its_online_steps_in_the_working_presets_only():
    from mole_cli.config import trial_config

    def clip(env, family, preset, **given):
        return trial_config(env=env, family=family, schedule="normal", method="continued", seed=0, preset=preset,
                            steps=10, **given).max_grad_norm

    assert [clip("crawler", "cripple", p) for p in ("full", "default", "test")] == [3.0] * 3
    assert clip("crawler", "cripple", "paper") is None  # the paper's plain step
    assert clip("crawler", "cripple", "full", max_grad_norm=0.0) == 0.0  # --max-grad-norm 0 turns it off
    assert clip("cheetah", "malfunction", "full") is None


def test_anchored_continued_steps_from_its_pulled_back_parameters():
    data = stream()
    rate = 0.25
    method = make_method("continued", loss_fn, prior(), MethodConfig(adapt_lr=CONFIG.adapt_lr, anchor=rate))
    expected = prior()
    for t in range(K, len(data) + 1):
        newest = data[t - K:t]
        method.observe(newest, newest)
        start = {k: (1 - rate) * v for k, v in expected.items()}  # θ* = 0: a quarter of the way back
        expected = sgd_step(loss_fn, start, newest, CONFIG.adapt_lr)
    for k in expected:
        torch.testing.assert_close(method.params_for_planning()[k], expected[k])


def test_continued_anchored_all_the_way_is_kshot_and_unanchored_is_the_papers():
    data = stream()
    methods = {a: make_method("continued", loss_fn, prior(), MethodConfig(adapt_lr=CONFIG.adapt_lr, anchor=a))
               for a in (0.0, 1.0)}
    paper = make_method("continued", loss_fn, prior(), MethodConfig(adapt_lr=CONFIG.adapt_lr))
    kshot = make_method("kshot", loss_fn, prior(), MethodConfig(adapt_lr=CONFIG.adapt_lr))
    for t in range(K, len(data) + 1):
        for m in (*methods.values(), paper, kshot):
            m.observe(data[t - K:t], data[t - K:t])
    for k in ("w", "b"):
        torch.testing.assert_close(methods[1.0].params_for_planning()[k], kshot.params_for_planning()[k])
        assert torch.equal(methods[0.0].params_for_planning()[k], paper.params_for_planning()[k])
    assert not torch.allclose(methods[0.0].params_for_planning()["b"], kshot.params_for_planning()["b"])


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_anchor_outside_zero_one_is_refused(bad):
    with pytest.raises(MoleError, match=r"anchor must be a number in \[0, 1\]"):
        MethodConfig(anchor=bad)
    with pytest.raises(MoleError, match=r"mixture anchor must be a number in \[0, 1\]"):
        MixtureConfig(anchor=bad)

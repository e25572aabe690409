"""MAML (mole_cli.learning.maml): adapt, the meta-gradient in its vmapped and loop forms, and train_prior."""

from __future__ import annotations

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.functional import sgd_step
from mole_cli.learning.maml import (
    OUTER_LR,
    adapt,
    adapted_loss,
    make_optimizer,
    meta_gradient,
    meta_gradient_loop,
    meta_step,
    split_tasks,
    steps_per_epoch,
    train_prior,
)
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.learning.transitions import Transitions

torch.set_num_threads(1)


def linear_tasks(n: int, length: int, g: torch.Generator) -> Transitions:
    """A family of linear dynamics: Δs = c_T · a with one slope c_T ~ U(-2, 2) per task (window).

    Shapes: -> (n, length, 1).
    """
    c = torch.rand(n, 1, 1, generator=g) * 4 - 2
    obs = torch.rand(n, length, 1, generator=g) * 2 - 1
    action = torch.rand(n, length, 1, generator=g) * 2 - 1
    return Transitions(obs, action, obs + c * action)


def _random_tasks(n=6, length=20, s=4, a=2, seed=0) -> Transitions:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, length, s, generator=g)
    action = torch.rand(n, length, a, generator=g) * 2 - 1
    delta = torch.tanh(obs @ torch.randn(s, s, generator=g)) * 0.3 + action.sum(-1, keepdim=True) * 0.2
    return Transitions(obs, action, obs + delta + 0.05 * torch.randn(n, length, s, generator=g))


@pytest.fixture(scope="module")
def setup():
    tasks = _random_tasks()
    cfg = ModelConfig(obs_dim=4, action_dim=2, hidden_sizes=(24, 24), input_keep=(1, 2, 3))
    model = DynamicsModel(cfg, Normaliser.fit(tasks, cfg))
    params = init_params(cfg, torch.Generator().manual_seed(0))
    return model, params, tasks


def _flat_norm(grads):
    return sum(float(v.square().sum()) for v in grads.values()) ** 0.5


def test_adapt_lowers_support_loss_and_leaves_prior_alone(setup):
    model, params, tasks = setup
    support = tasks[:8]
    support = Transitions(support.obs[0], support.action[0], support.next_obs[0])
    before = {k: v.clone() for k, v in params.items()}
    phi = adapt(model, params, support, lr=0.01)
    assert float(model.loss(phi, support)) < float(model.loss(params, support))
    assert all(torch.equal(before[k], params[k]) for k in params)
    assert not any(v.requires_grad for v in phi.values())
    # a plain LossFn works as well as a model
    phi2 = adapt(model.loss, params, support, lr=0.01)
    assert all(torch.equal(phi[k], phi2[k]) for k in phi)


def test_split_tasks_k_and_m_may_differ_and_bad_splits_are_errors(setup):
    _, _, tasks = setup
    sup, qry = split_tasks(tasks, k=5, m=9)
    assert len(sup) == 5 and len(qry) == 9
    torch.testing.assert_close(qry.obs, tasks.obs[:, 5:14])
    assert len(split_tasks(tasks, k=5)[1]) == 15
    for k, m in [(0, 5), (5, 0), (15, 9)]:
        with pytest.raises(MoleError):
            split_tasks(tasks, k=k, m=m)


@pytest.mark.parametrize("lowrank", [True, False], ids=["low-rank", "torch.func"])
@pytest.mark.parametrize("first_order", [False, True])
def test_vectorised_meta_gradients_equal_the_per_task_loop(setup, first_order, lowrank):
    model, params, tasks = setup
    gv, rv = meta_gradient(model, params, tasks, k=7, m=11, first_order=first_order, lowrank=lowrank)
    gl, rl = meta_gradient_loop(model, params, tasks, k=7, m=11, first_order=first_order)
    for name in params:
        torch.testing.assert_close(gv[name], gl[name], rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(rv.outer_loss, rl.outer_loss)
    torch.testing.assert_close(rv.pre_loss, rl.pre_loss)


@pytest.mark.parametrize("lowrank", [True, False], ids=["low-rank", "torch.func"])
@pytest.mark.parametrize("first_order", [False, True])
def test_clipped_meta_gradients_equal_the_per_task_loop_and_differ_from_unclipped(setup, first_order, lowrank):
    model, params, tasks = setup
    clip = _median_support_grad_norm(model, params, tasks, 7)
    gv, rv = meta_gradient(model, params, tasks, k=7, m=11, first_order=first_order, lowrank=lowrank, max_norm=clip)
    gl, rl = meta_gradient_loop(model, params, tasks, k=7, m=11, first_order=first_order, max_norm=clip)
    for name in params:
        torch.testing.assert_close(gv[name], gl[name], rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(rv.outer_loss, rl.outer_loss)
    free, _ = meta_gradient(model, params, tasks, k=7, m=11, first_order=first_order, lowrank=lowrank)
    assert not torch.allclose(gv["l0.weight"], free["l0.weight"], rtol=1e-3)


def test_meta_gradient_reaches_every_parameter_and_second_order_differs_slightly(setup):
    model, params, tasks = setup
    g2, _ = meta_gradient(model, params, tasks, k=8, m=8, first_order=False)
    g1, _ = meta_gradient(model, params, tasks, k=8, m=8, first_order=True)
    for name, value in g2.items():
        assert value.shape == params[name].shape
        assert float(value.abs().max()) > 0, f"no meta-gradient reaches {name}"
    rel = _flat_norm({k: g2[k] - g1[k] for k in g2}) / _flat_norm(g2)
    assert 1e-6 < rel < 0.5


def test_first_order_gradient_is_query_gradient_at_adapted_params(setup):
    model, params, tasks = setup
    g1, _ = meta_gradient(model, params, tasks, k=8, m=8, first_order=True)
    sup, qry = split_tasks(tasks, 8, 8)
    expected = {k: torch.zeros_like(v) for k, v in params.items()}
    for b in range(tasks.obs.shape[0]):
        s = Transitions(sup.obs[b], sup.action[b], sup.next_obs[b])
        q = Transitions(qry.obs[b], qry.action[b], qry.next_obs[b])
        phi = {k: v.requires_grad_(True) for k, v in adapt(model, params, s).items()}
        grads = torch.autograd.grad(model.loss(phi, q), list(phi.values()))
        for k, gk in zip(phi, grads):
            expected[k] += gk / tasks.obs.shape[0]
    for k in params:
        torch.testing.assert_close(g1[k], expected[k], rtol=1e-4, atol=1e-7)


def test_second_order_meta_gradient_matches_finite_differences():
    """Directional derivative of the MAML objective, float64, against central differences."""
    g = torch.Generator().manual_seed(0)
    tasks = Transitions(*(torch.randn(4, 10, 3, generator=g, dtype=torch.float64) for _ in range(3)))

    def loss(p, batch):
        pred = torch.tanh(torch.cat([batch.obs, batch.action], -1) @ p["w"]) @ p["v"]
        return (pred - batch.next_obs).square().mean()

    params = {"w": torch.randn(6, 5, generator=g, dtype=torch.float64),
              "v": torch.randn(5, 3, generator=g, dtype=torch.float64)}
    direction = {k: torch.randn(v.shape, generator=g, dtype=torch.float64) for k, v in params.items()}
    lr, eps = 0.3, 1e-5

    def objective(p):
        return float(meta_gradient(loss, p, tasks, k=4, m=6, inner_lr=lr)[1].outer_loss)

    grads, _ = meta_gradient(loss, params, tasks, k=4, m=6, inner_lr=lr)
    analytic = sum(float((grads[k] * direction[k]).sum()) for k in params)
    plus = objective({k: params[k] + eps * direction[k] for k in params})
    minus = objective({k: params[k] - eps * direction[k] for k in params})
    assert analytic == pytest.approx((plus - minus) / (2 * eps), rel=1e-6)
    fo, _ = meta_gradient(loss, params, tasks, k=4, m=6, inner_lr=lr, first_order=True)
    assert sum(float((fo[k] * direction[k]).sum()) for k in params) != pytest.approx(analytic, rel=1e-3)


@pytest.mark.parametrize("k,m", [(8, 8), (5, 11)])
def test_adapted_loss_low_rank_equals_per_task_adaptation(setup, k, m):
    model, params, tasks = setup
    fast = adapted_loss(model, params, tasks, k=k, m=m, inner_lr=0.05)
    slow = adapted_loss(model, params, tasks, k=k, m=m, inner_lr=0.05, lowrank=False)
    assert fast[0] == slow[0]
    assert fast[1] == pytest.approx(slow[1], rel=1e-6)
    assert fast[1] < fast[0]  # one step at this rate helps on these windows: the step is really taken


def _task(batch, i):
    return Transitions(batch.obs[i], batch.action[i], batch.next_obs[i])


def _median_support_grad_norm(model, params, tasks, k):
    """A clip that binds on half of the windows, so both branches of min(1, c / norm) run. It lies
    midway between two windows' norms: at a norm equal to the clip the scale's derivative jumps,
    and float rounding would decide which side each path takes."""
    support, _ = split_tasks(tasks, k, 8)
    norms = sorted(_flat_norm(torch.func.grad(model.loss)(params, _task(support, i)))
                   for i in range(support.obs.shape[0]))
    low, high = norms[len(norms) // 2 - 1], norms[len(norms) // 2]
    assert high > low * 1.01, norms
    return (low + high) / 2


@pytest.mark.parametrize("lowrank", [True, False], ids=["low-rank", "torch.func"])
def test_adapted_loss_with_a_clip_equals_clipped_sgd_steps_per_task(setup, lowrank):
    from mole_cli.learning.functional import sgd_step

    model, params, tasks = setup
    clip = _median_support_grad_norm(model, params, tasks, 8)
    _, after = adapted_loss(model, params, tasks, k=8, m=8, inner_lr=0.05, max_norm=clip, lowrank=lowrank)
    support, query = split_tasks(tasks, 8, 8)
    task = _task

    n = support.obs.shape[0]
    by_task = [float(model.loss(sgd_step(model.loss, params, task(support, i), 0.05, max_norm=clip), task(query, i)))
               for i in range(n)]
    assert after == pytest.approx(sum(by_task) / len(by_task), rel=1e-5)
    _, free = adapted_loss(model, params, tasks, k=8, m=8, inner_lr=0.05)
    assert after != pytest.approx(free, rel=1e-4)  # ten times the tolerance the equality above is held to


def test_meta_step_updates_params_in_place_and_reports_losses(setup):
    model, params, tasks = setup
    theta = {k: v.clone() for k, v in params.items()}
    opt = make_optimizer(theta, lr=1e-3)
    before_pre, before_post = adapted_loss(model, theta, tasks, k=8, m=8)
    result = meta_step(model, theta, opt, tasks, k=8, m=8)
    assert float(result.outer_loss) == pytest.approx(before_post, rel=1e-5)
    assert float(result.pre_loss) == pytest.approx(before_pre, rel=1e-5)
    assert all(not torch.equal(theta[k], params[k]) for k in params)
    # Adam's first step moves every weight by about lr in the direction of -sign(grad)
    assert float((theta["l0.weight"] - params["l0.weight"]).abs().max()) == pytest.approx(1e-3, rel=1e-2)
    leaves = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
    with pytest.raises(MoleError):  # results of ops on leaves cannot be optimised in place
        make_optimizer({k: v * 1.0 for k, v in leaves.items()})


def test_the_fused_adam_takes_torchs_reference_adam_steps(setup):
    """``functional.adam`` (fused kernel) against torch's per-tensor Adam: the same steps to float rounding."""
    model, params, tasks = setup
    fused = {k: v.clone() for k, v in params.items()}
    reference = {k: v.clone().requires_grad_(True) for k, v in params.items()}
    opt_fused = make_optimizer(fused)
    opt_reference = torch.optim.Adam(list(reference.values()), lr=OUTER_LR, foreach=False)
    assert opt_fused.defaults["fused"] and not opt_reference.defaults["fused"]
    for _ in range(5):
        for theta, opt in ((fused, opt_fused), (reference, opt_reference)):
            grads, _ = meta_gradient(model, theta, tasks, k=8, m=8, with_pre=False)
            for name, value in theta.items():
                value.grad = grads[name]
            opt.step()
    for k in params:
        torch.testing.assert_close(fused[k], reference[k], rtol=1e-5, atol=1e-6)
    assert not torch.equal(fused["l0.weight"], params["l0.weight"])


def test_steps_per_epoch_covers_the_data_once():
    assert steps_per_epoch(2400, meta_batch=16, k=16, m=16) == 5
    assert steps_per_epoch(10, meta_batch=16, k=16, m=16) == 1


def test_train_prior_is_deterministic_for_a_seed(setup):
    model, params, _ = setup

    def sampler(n, k, m, gen):
        return _random_tasks(n=n, length=k + m, seed=int(torch.randint(1 << 30, (1,), generator=gen)))

    def run(seed, vectorised=True):
        return train_prior(model, params, sampler, epochs=2, steps_per_epoch=3, k=6, m=6, meta_batch=4,
                           generator=torch.Generator().manual_seed(seed), vectorised=vectorised)

    a, b, c = run(1), run(1), run(2)
    assert all(torch.equal(a.params[k], b.params[k]) for k in params)
    assert [h.train_loss for h in a.history] == [h.train_loss for h in b.history]
    assert not torch.equal(a.params["l0.weight"], c.params["l0.weight"])
    loop = run(1, vectorised=False)
    for k in params:
        torch.testing.assert_close(loop.params[k], a.params[k], rtol=1e-4, atol=1e-5)


def test_the_pre_adaptation_training_loss_is_only_measured_on_request_and_changes_nothing_else(setup):
    model, params, tasks = setup

    def run(with_pre):
        return train_prior(model, params, lambda n, k, m, gen: tasks, epochs=2, steps_per_epoch=1, k=8, m=8,
                           meta_batch=len(tasks.obs), generator=torch.Generator().manual_seed(0), with_pre=with_pre)

    plain, tracked = run(False), run(True)
    assert all(torch.equal(plain.params[k], tracked.params[k]) for k in params)
    assert [h.train_loss for h in plain.history] == [h.train_loss for h in tracked.history]
    assert all(h.pre_loss is None for h in plain.history)
    _, first = meta_gradient(model, params, tasks, k=8, m=8)  # the first epoch's one step starts from params
    assert tracked.history[0].pre_loss == pytest.approx(float(first.pre_loss), rel=1e-5)
    assert tracked.history[1].pre_loss != pytest.approx(tracked.history[0].pre_loss, rel=1e-4)


def test_maml_prior_adapts_to_held_out_linear_tasks_better_than_a_plain_model():
    """The toy family Δs = c_T · a: one step from the MAML prior fits a new slope; a plain
    model (which can only learn the average slope, 0) barely moves in one step."""
    g = torch.Generator().manual_seed(0)
    cfg = ModelConfig(obs_dim=1, action_dim=1, hidden_sizes=(32, 32))
    pool = linear_tasks(64, 32, g)
    model = DynamicsModel(cfg, Normaliser.fit(pool, cfg))
    p0 = init_params(cfg, torch.Generator().manual_seed(1))
    logs = []
    prior = train_prior(model, p0, lambda n, k, m, gen: linear_tasks(n, k + m, gen), epochs=6,
                        steps_per_epoch=50, generator=torch.Generator().manual_seed(2), k=8, m=8,
                        meta_batch=16, inner_lr=0.01, callback=logs.append,
                        val_tasks=linear_tasks(16, 16, torch.Generator().manual_seed(7)), with_pre=True)
    assert [lg.epoch for lg in logs] == list(range(1, 7))
    assert logs[-1].train_loss < 0.7 * logs[0].train_loss
    assert logs[-1].val_loss is not None and logs[-1].pre_loss is not None

    held_out = linear_tasks(64, 16, torch.Generator().manual_seed(99))
    maml_before, maml_after = adapted_loss(model, prior.params, held_out, k=8, m=8, inner_lr=0.01)
    flat = Transitions(pool.obs.reshape(-1, 1), pool.action.reshape(-1, 1), pool.next_obs.reshape(-1, 1))
    plain = train_supervised(model, p0, flat, epochs=30, batch_size=64,
                             generator=torch.Generator().manual_seed(3)).params
    _, plain_after = adapted_loss(model, plain, held_out, k=8, m=8, inner_lr=0.01)
    assert maml_after < 0.6 * maml_before
    assert maml_after < 0.6 * plain_after


def test_low_rank_path_needs_the_mlp_model(setup):
    model, params, tasks = setup
    with pytest.raises(MoleError, match="low-rank"):
        meta_gradient(model.loss, params, tasks, k=8, m=8, lowrank=True)


def test_learned_inner_step_gradient_matches_finite_differences():
    import math

    from mole_cli.learning.maml import split_tasks
    from mole_cli.learning.maml_mlp import mlp_maml_outer_loss, mlp_meta_gradient

    torch.manual_seed(0)
    cfg = ModelConfig(3, 1, (8,), (0, 1, 2))
    data = Transitions(torch.randn(4, 12, 3), torch.randn(4, 12, 1), torch.randn(4, 12, 3))
    model = DynamicsModel(cfg, Normaliser.identity(cfg))
    params = init_params(cfg, torch.Generator().manual_seed(0))
    params = {k: v.double() for k, v in params.items()}
    model = DynamicsModel(cfg, Normaliser(**{k: v.double() for k, v in Normaliser.identity(cfg).tensors().items()}))
    data = Transitions(data.obs.double(), data.action.double(), data.next_obs.double())
    sup, qry = split_tasks(data, 6, 6)
    log_lr = {n: torch.tensor(math.log(0.05 * (i + 1)), dtype=torch.float64) for i, n in enumerate(params)}
    grads, outer, _ = mlp_meta_gradient(model, params, sup, qry, 0.0, log_lr=log_lr)
    for name in params:
        eps = 1e-6
        def loss_at(delta):
            lr = {n: (v + (delta if n == name else 0.0)).exp() for n, v in log_lr.items()}
            return float(mlp_maml_outer_loss(model, params, sup, qry, lr))
        fd = (loss_at(eps) - loss_at(-eps)) / (2 * eps)
        assert float(grads[f"lr:{name}"]) == pytest.approx(fd, rel=1e-4, abs=1e-9)


def test_train_prior_learns_per_tensor_step_sizes_that_adapt_better_than_a_too_small_fixed_one():
    """On Δs = c_T · a, starting from a step too small to fit a slope in one step, learning the
    per-tensor step sizes raises them and beats the same training at the fixed small step."""
    cfg = ModelConfig(obs_dim=1, action_dim=1, hidden_sizes=(32, 32))
    pool = linear_tasks(64, 32, torch.Generator().manual_seed(0))
    model = DynamicsModel(cfg, Normaliser.fit(pool, cfg))
    p0 = init_params(cfg, torch.Generator().manual_seed(1))
    sampler = lambda n, k, m, gen: linear_tasks(n, k + m, gen)  # noqa: E731
    val = linear_tasks(16, 16, torch.Generator().manual_seed(7))
    common = dict(epochs=6, steps_per_epoch=50, k=8, m=8, meta_batch=16, inner_lr=0.001, outer_lr=0.01, val_tasks=val)
    fixed = train_prior(model, p0, sampler, generator=torch.Generator().manual_seed(2), **common)
    learned = train_prior(model, p0, sampler, generator=torch.Generator().manual_seed(2), learn_inner_lr=True,
                          **common)
    assert fixed.inner_lr is None
    assert set(learned.inner_lr) == set(p0) and all(v > 0 for v in learned.inner_lr.values())
    assert max(learned.inner_lr.values()) > 0.005  # grown from 0.001 where a step is needed
    held_out = linear_tasks(64, 16, torch.Generator().manual_seed(99))
    _, fixed_after = adapted_loss(model, fixed.params, held_out, 8, 8, 0.001)
    _, learned_after = adapted_loss(model, learned.params, held_out, 8, 8, learned.inner_lr)
    assert learned_after < 0.8 * fixed_after
    _, val_post = adapted_loss(model, learned.params, val, 8, 8, learned.inner_lr)
    assert val_post == pytest.approx(learned.history[-1].val_loss)


def _unit_steps(params, seed=5):
    """Random positive per-unit steps: a vector per bias, two factors per weight."""
    g = torch.Generator().manual_seed(seed)
    steps = {}
    for name, value in params.items():
        if value.dim() == 2:
            steps[name + ":out"] = 0.02 + 0.1 * torch.rand(value.shape[0], generator=g)
            steps[name + ":in"] = 0.5 + torch.rand(value.shape[1], generator=g)
        else:
            steps[name] = 0.02 + 0.1 * torch.rand(value.shape, generator=g)
    return steps


@pytest.mark.parametrize("clip", [None, 0.5])
def test_a_per_unit_step_on_the_low_rank_path_equals_the_full_step_matrix_per_task(setup, clip):
    """η_jk = a_j b_k, factored on the low-rank path, against autograd with the η matrix itself."""
    model, params, tasks = setup
    steps = _unit_steps(params)
    full = {n: steps[n] if n in steps else torch.outer(steps[n + ":out"], steps[n + ":in"]) for n in params}
    low, r_low = meta_gradient(model, params, tasks, k=7, m=11, inner_lr=steps, max_norm=clip)
    loop, r_loop = meta_gradient_loop(model, params, tasks, k=7, m=11, inner_lr=full, max_norm=clip)
    for name in params:
        torch.testing.assert_close(low[name], loop[name], rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(r_low.outer_loss, r_loop.outer_loss)
    mean_step = float(torch.cat([v.flatten() for v in full.values()]).mean())
    _, scalar = adapted_loss(model, params, tasks, k=7, m=11, inner_lr=mean_step, max_norm=clip)
    assert float(r_low.outer_loss) != pytest.approx(scalar, rel=1e-4)  # the units' own steps, not their mean
    # The online step reads the same factored steps (functional.step_for builds the matrix).
    support, query = split_tasks(tasks, 7, 11)
    one = Transitions(support.obs[0], support.action[0], support.next_obs[0])
    stepped = sgd_step(model.loss, params, one, steps)
    for name in params:
        torch.testing.assert_close(stepped[name], sgd_step(model.loss, params, one, full)[name])


def test_train_prior_learns_per_unit_steps_from_eta_and_validates_with_them():
    cfg = ModelConfig(obs_dim=1, action_dim=1, hidden_sizes=(16, 16))
    pool = linear_tasks(64, 32, torch.Generator().manual_seed(0))
    model = DynamicsModel(cfg, Normaliser.fit(pool, cfg))
    p0 = init_params(cfg, torch.Generator().manual_seed(1))
    val = linear_tasks(16, 16, torch.Generator().manual_seed(7))
    learned = train_prior(model, p0, lambda n, k, m, gen: linear_tasks(n, k + m, gen), epochs=3, steps_per_epoch=20,
                          generator=torch.Generator().manual_seed(2), k=8, m=8, meta_batch=8, inner_lr=0.01,
                          outer_lr=0.01, val_tasks=val, learn_inner_lr=True, learned_shape="units")
    steps = learned.inner_lr
    assert set(steps) == {"l0.weight:out", "l0.weight:in", "l0.bias", "l1.weight:out", "l1.weight:in", "l1.bias",
                          "l2.weight:out", "l2.weight:in", "l2.bias"}
    assert steps["l1.weight:out"].shape == (16,) and steps["l1.weight:in"].shape == (16,)
    assert all(bool((v > 0).all()) for v in steps.values())
    assert float(steps["l1.weight:out"].std()) > 0  # the units learned different steps
    _, val_post = adapted_loss(model, learned.params, val, 8, 8, steps)
    assert val_post == pytest.approx(learned.history[-1].val_loss)
    with pytest.raises(MoleError, match="valid choices: tensor, units"):
        train_prior(model, p0, lambda n, k, m, gen: linear_tasks(n, k + m, gen), epochs=1, steps_per_epoch=1,
                    generator=torch.Generator().manual_seed(2), learn_inner_lr=True, learned_shape="rows")

"""Random-shooting MPC (paper appendix "Controller") against closed-form returns."""

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.planning.planner import PlannerConfig, RandomShooting


def integrator(obs, action):
    """next_obs = obs + action (S = A)."""
    return obs + action


def progress(obs, action, next_obs):
    """Reward = the step's progress along the first coordinate."""
    return next_obs[:, 0] - obs[:, 0]


def make(n=200, h=5, low=(-1.0, -1.0), high=(1.0, 1.0), seed=0, precision="fp32"):
    return RandomShooting(PlannerConfig(n, h, precision), torch.tensor(low), torch.tensor(high), seed=seed)


def test_predicted_return_is_the_closed_form_of_the_chosen_sequence():
    result = make().plan(integrator, progress, torch.zeros(2))
    # On the integrator the return of a sequence is the sum of its first-coordinate actions.
    assert result.predicted_return == pytest.approx(float(result.sequence[:, 0].sum()), abs=1e-5)
    torch.testing.assert_close(result.action, result.sequence[0])
    assert result.sequence.shape == (5, 2) and result.action.shape == (2,)


def test_chosen_sequence_is_the_best_of_all_candidates():
    seen = []

    def recording(obs, action):
        seen.append(action.clone())
        return integrator(obs, action)

    result = make(n=300, h=4).plan(recording, progress, torch.zeros(2))
    candidates = torch.stack(seen)  # (H, N, A)
    returns = candidates[:, :, 0].sum(0)
    assert result.predicted_return == pytest.approx(float(returns.max()), abs=1e-5)
    assert len(seen) == 4 and candidates.shape == (4, 300, 2)  # one batched call per horizon step


def test_enough_candidates_choose_a_first_action_near_the_bound():
    result = make(n=4000, h=1).plan(integrator, progress, torch.zeros(2))
    assert float(result.action[0]) > 0.99
    assert result.predicted_return > 0.99


def test_actions_stay_in_an_asymmetric_box():
    low, high = (-0.5, 2.0), (0.25, 3.0)
    planner = make(n=500, h=3, low=low, high=high)
    seen = []
    planner.plan(lambda o, a: seen.append(a.clone()) or integrator(o, a), progress, torch.zeros(2))
    actions = torch.cat(seen)
    assert bool((actions >= torch.tensor(low)).all()) and bool((actions <= torch.tensor(high)).all())
    assert float(actions[:, 1].min()) < 2.05 and float(actions[:, 1].max()) > 2.95  # the box is covered


def test_same_seed_same_plan_and_new_draws_each_step():
    a, b = make(seed=7), make(seed=7)
    obs = torch.tensor([0.3, -0.2])
    ra1, rb1 = a.plan(integrator, progress, obs), b.plan(integrator, progress, obs)
    torch.testing.assert_close(ra1.sequence, rb1.sequence)
    ra2 = a.plan(integrator, progress, obs)
    assert not torch.equal(ra1.sequence, ra2.sequence)  # replanning draws fresh candidates
    assert not torch.equal(make(seed=8).plan(integrator, progress, obs).sequence, ra1.sequence)


def test_nan_predictions_are_never_chosen():
    def broken(obs, action):
        nxt = obs + action
        nxt[action[:, 0] > 0] = float("nan")  # every "good" candidate diverges
        return nxt

    result = make().plan(broken, progress, torch.zeros(2))
    assert float(result.action[0]) <= 0 and torch.isfinite(torch.tensor(result.predicted_return))


def test_plan_returns_normal_tensors_usable_by_autograd():
    result = make().plan(integrator, progress, torch.zeros(2))
    assert not result.action.is_inference()
    w = torch.ones(2, requires_grad=True)
    (w * result.action).sum().backward()
    torch.testing.assert_close(w.grad, result.action)


def test_bf16_autocast_keeps_states_fp32_and_plans_alike():
    w = torch.randn(4, 2, generator=torch.Generator().manual_seed(0))
    dtypes = []

    def linear_model(obs, action):
        delta = torch.cat([obs, action], -1) @ w  # bf16 under autocast
        dtypes.append((obs.dtype, delta.dtype))
        return obs + delta

    r32 = make(seed=3).plan(linear_model, progress, torch.zeros(2))
    n32 = len(dtypes)
    r16 = make(seed=3, precision="bf16").plan(linear_model, progress, torch.zeros(2))
    assert dtypes[0] == (torch.float32, torch.float32)
    assert all(d == (torch.float32, torch.bfloat16) for d in dtypes[n32:])
    assert r16.predicted_return == pytest.approx(r32.predicted_return, rel=0.05)


def _noisy(scale, seed=1):
    """The integrator with a fixed per-call error: a stand-in for bf16's rounding of a model."""
    gen = torch.Generator().manual_seed(seed)

    def predict(obs, action):
        return obs + action + scale * torch.randn(obs.shape, generator=gen)

    return predict


@pytest.mark.parametrize("rescore", [16, 500])
def test_bf16_finalists_rescored_in_fp32_pick_the_fp32_choice(rescore):
    exact = make(n=500, h=5, seed=4).plan(integrator, progress, torch.zeros(2))
    planner = RandomShooting(PlannerConfig(500, 5, "bf16", rescore), torch.tensor((-1.0, -1.0)),
                             torch.tensor((1.0, 1.0)), seed=4)
    result = planner.plan(_noisy(0.3), progress, torch.zeros(2), predict_fp32=integrator)
    torch.testing.assert_close(result.sequence, exact.sequence)
    # The reported return is the fp32 one of the chosen sequence, not its noisy bf16 score.
    assert result.predicted_return == pytest.approx(exact.predicted_return, abs=1e-5)


def test_without_rescoring_the_rounding_changes_the_choice():
    exact = make(n=500, h=5, seed=4).plan(integrator, progress, torch.zeros(2))
    for rescore, fp32 in ((0, integrator), (16, None)):  # off, or no fp32 model to re-score with
        planner = RandomShooting(PlannerConfig(500, 5, "bf16", rescore), torch.tensor((-1.0, -1.0)),
                                 torch.tensor((1.0, 1.0)), seed=4)
        result = planner.plan(_noisy(0.3), progress, torch.zeros(2), predict_fp32=fp32)
        assert not torch.equal(result.sequence, exact.sequence)


def test_fp32_planner_ignores_the_rescoring_model():
    calls = []
    result = make(n=100, h=3, seed=2).plan(integrator, progress, torch.zeros(2),
                                            predict_fp32=lambda o, a: calls.append(1) or integrator(o, a))
    assert not calls
    assert result.predicted_return == pytest.approx(float(result.sequence[:, 0].sum()), abs=1e-5)


def test_invalid_config_raises():
    with pytest.raises(MoleError):
        PlannerConfig(n_candidates=0)
    with pytest.raises(MoleError, match="precision"):
        PlannerConfig(precision="fp8")
    with pytest.raises(MoleError, match="rescore"):
        PlannerConfig(rescore=-1)
    with pytest.raises(MoleError):
        RandomShooting(PlannerConfig(), torch.ones(2), torch.zeros(2))


# --- CEM and MPPI -----------------------------------------------------------------------------

from mole_cli.planning.planner import (  # noqa: E402
    PLANNER_DEFAULTS,
    PLANNERS,
    make_planner,
    mppi_weights,
    planner_config,
)


def first_coordinate_sum(actions):
    """Scores of (H, N, A) candidates on the integrator: the summed first-coordinate action."""
    return actions[:, :, 0].sum(0)


def recording(evaluate):
    seen = []

    def wrapped(actions):
        seen.append(actions.clone())
        return evaluate(actions)

    return wrapped, seen


@pytest.mark.parametrize("kind", PLANNERS)
def test_every_default_fits_the_papers_budget(kind):
    cfg = planner_config(kind)
    assert cfg.budget <= 1000 * 10
    assert cfg.n_candidates == PLANNER_DEFAULTS[kind].get("n_candidates", PlannerConfig.n_candidates)


def test_cem_refits_to_the_top_scoring_candidates():
    cfg = planner_config("cem", n_candidates=50, elites=5, iterations=2, horizon=3, momentum=0.25)
    planner = make_planner(cfg, -torch.ones(2), torch.ones(2), seed=1)
    evaluate, seen = recording(first_coordinate_sum)
    planner.plan_with(evaluate)
    first, second = seen
    top = torch.topk(first_coordinate_sum(first), 5).indices
    expected = 0.25 * torch.zeros(3, 2) + 0.75 * first[:, top].mean(1)
    # The second round's first candidate is the refitted mean itself.
    torch.testing.assert_close(second[:, 0], expected)
    worst = torch.topk(-first_coordinate_sum(first), 5).indices  # what a reversed sort would pick
    assert not torch.allclose(second[:, 0], 0.75 * first[:, worst].mean(1))


def test_cem_executes_the_best_sequence_it_evaluated():
    planner = make_planner(planner_config("cem", n_candidates=40, elites=4, iterations=3, horizon=2),
                           -torch.ones(2), torch.ones(2), seed=0)
    evaluate, seen = recording(first_coordinate_sum)
    result = planner.plan_with(evaluate)
    every = torch.cat(seen, dim=1)
    best = int(torch.argmax(first_coordinate_sum(every)))
    torch.testing.assert_close(result.sequence, every[:, best])
    assert result.predicted_return == pytest.approx(float(first_coordinate_sum(every).max()))


def test_mppi_weights_match_the_closed_form():
    r = torch.tensor([1.0, 2.0, 4.0, 4.0])
    lam = 0.5
    spread = float(r.std(unbiased=False))
    expected = torch.exp((r - 4.0) / (lam * spread))
    torch.testing.assert_close(mppi_weights(r, lam), expected / expected.sum())
    torch.testing.assert_close(mppi_weights(torch.full((4,), 3.0), lam), torch.full((4,), 0.25))
    w = mppi_weights(torch.tensor([1.0, float("nan"), 2.0]), lam)
    assert float(w[1]) == 0.0 and float(w.sum()) == pytest.approx(1.0)


def test_mppi_executes_the_weighted_mean_of_its_candidates():
    cfg = planner_config("mppi", n_candidates=64, iterations=1, horizon=3, temperature=0.3)
    planner = make_planner(cfg, -torch.ones(2), torch.ones(2), seed=2)
    evaluate, seen = recording(first_coordinate_sum)
    result = planner.plan_with(evaluate)
    (actions,) = seen
    w = mppi_weights(first_coordinate_sum(actions), 0.3)
    torch.testing.assert_close(result.sequence, torch.einsum("n,hna->ha", w, actions))
    assert float(result.action[0]) > 0  # the weights favour forward first actions


@pytest.mark.parametrize("kind", ["cem", "mppi"])
def test_sampling_planners_stay_in_bounds_are_seeded_and_warm_start(kind):
    low, high = torch.tensor((-0.5, 2.0)), torch.tensor((0.25, 3.0))

    def run(seed):
        planner = make_planner(planner_config(kind, n_candidates=30, horizon=4), low, high, seed=seed)
        evaluate, seen = recording(first_coordinate_sum)
        results = [planner.plan_with(evaluate) for _ in range(3)]
        return results, seen

    results, seen = run(5)
    every = torch.cat(seen, dim=1)
    assert bool((every >= low).all()) and bool((every <= high).all())
    again, _ = run(5)
    for a, b in zip(results, again):
        torch.testing.assert_close(a.sequence, b.sequence)
    other, _ = run(6)
    assert not torch.equal(results[0].sequence, other[0].sequence)
    # The next plan starts from this plan's final mean shifted by one step (the last step repeated).
    planner = make_planner(planner_config(kind, n_candidates=30, horizon=4), low, high, seed=5)
    planner.plan_with(first_coordinate_sum)
    carried = planner._mean.clone()
    evaluate, seen = recording(first_coordinate_sum)
    planner.plan_with(evaluate)
    torch.testing.assert_close(seen[0][:, 0], torch.cat([carried[1:], carried[-1:]]))


def test_time_correlated_noise_has_the_asked_correlation():
    cfg = planner_config("mppi", n_candidates=20000, horizon=2, smoothing=0.8)
    planner = make_planner(cfg, -torch.ones(1), torch.ones(1), seed=0)
    z = planner._noise(20000)
    corr = float(torch.corrcoef(torch.stack([z[0, :, 0], z[1, :, 0]]))[0, 1])
    assert corr == pytest.approx(0.8, abs=0.02)
    assert float(z[1].std()) == pytest.approx(1.0, abs=0.02)  # marginal variance kept


@pytest.mark.parametrize("bad", [dict(kind="ilqr"), dict(kind="cem", elites=0), dict(kind="cem", elites=300),
                                 dict(smoothing=1.0), dict(smoothing=float("nan")), dict(temperature=0.0),
                                 dict(noise=float("inf")), dict(iterations=0), dict(momentum=-0.1)])
def test_bad_planner_settings_are_refused(bad):
    with pytest.raises(MoleError):
        PlannerConfig(**{"n_candidates": 200, **bad})


def test_planner_settings_parse_to_their_field_types():
    from mole_cli.planning.planner import parse_planner_settings

    parsed = parse_planner_settings("elites=10,iterations=3,smoothing=0.25")
    assert parsed == {"elites": 10, "iterations": 3, "smoothing": 0.25}
    assert isinstance(parsed["elites"], int)  # an "int | None" field is still an int
    assert planner_config("cem", **parsed).elites == 10
    with pytest.raises(MoleError):
        parse_planner_settings("kind=rs")


def test_only_bf16_random_shooting_asks_for_an_fp32_predict():
    assert PlannerConfig(precision="bf16").rescores
    assert not PlannerConfig(precision="fp32").rescores
    assert not planner_config("cem", precision="bf16").rescores

"""MOLe's online mixture (paper Sec. 4, Algorithm 1) on tiny analytic systems."""

import math

import pytest
import torch

from mole_cli.config import MAX_COMPONENTS, WORKING_MIXTURE, trial_config
from mole_cli.errors import MoleError
from mole_cli.learning.transitions import Transitions
from mole_cli.online.crp import COUNT_FLOOR
from mole_cli.online.mixture import (
    MixtureConfig,
    OnlineMixture,
    log_likelihood,
    posterior,
)

S = 2  # state and action width of the analytic system
K = 4  # window length (transitions)


def gain_loss(params, batch):
    """next_obs = obs + w ⊙ action; mean squared error over all values."""
    return ((batch.obs + batch.action * params["w"] - batch.next_obs) ** 2).mean()


def switching_stream(gains, steps_per_task, seed=0):
    """Transitions of next = obs + g·action, g switching per segment. Rademacher actions, so
    a² = 1 and one SGD step of lr S/2 = 1 from any w lands exactly on the window's mean gain."""
    g = torch.Generator().manual_seed(seed)
    gain = torch.tensor([x for x in gains for _ in range(steps_per_task)])
    n = gain.numel()
    action = torch.randint(0, 2, (n, S), generator=g).float() * 2 - 1
    obs = torch.randn(n, S, generator=g)
    return Transitions(obs, action, obs + gain[:, None] * action)


def windows(stream, t, k=K):
    """The newest k transitions up to t and the k before them (shorter early in a trial)."""
    return stream[max(0, t - k):t], stream[max(0, t - 2 * k):max(0, t - k)]


# A prior "chosen so one step adapts" (w = 0, proposal lr 1 lands on the window's gain), a slow
# M step, and a CRP that needs clear evidence for a new task. Robust: 2 creations for
# β in [0.03, 0.1] and temperature in [0.05, 0.15].
ABA = MixtureConfig(alpha=0.01, lr=0.05, likelihood="temperature", temperature=0.1, proposal_lr=1.0)


def run(config, stream, prior=None, k=K):
    mix = OnlineMixture(gain_loss, prior or {"w": torch.zeros(S)}, config)
    steps = [mix.step(*windows(stream, t, k)) for t in range(1, len(stream) + 1)]
    return mix, steps


def hand_posterior(losses, counts, alpha, n_values, config, include_new):
    """P_i ∝ exp(ll_i)·prior_i written out with math, for comparison."""
    if config.likelihood == "temperature":
        ll = [-x / config.temperature for x in losses]
    else:
        ll = [-0.5 * n_values * x / config.sigma2 for x in losses]
    c = [max(x, COUNT_FLOOR) for x in counts]
    denom = sum(c) + alpha
    prior = [x / denom for x in c] + ([alpha / denom] if include_new else [])
    w = [math.exp(a) * p for a, p in zip(ll, prior)]
    return [x / sum(w) for x in w]


def test_first_step_assigns_the_window_to_the_prior_component():
    stream = switching_stream([1.0], 8)
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, ABA)
    step = mix.step(*windows(stream, 4))
    assert step.probs.tolist() == [1.0] and step.n_components == 1 and not step.created
    torch.testing.assert_close(mix.counts, torch.ones(1, dtype=torch.float64))
    # M step with P = 1: w ← 0 − β·∇ = β·mean gain (the gradient is w − mean gain here).
    torch.testing.assert_close(mix.components[0]["w"], torch.full((S,), ABA.lr))


@pytest.mark.parametrize("likelihood", ["temperature", "gaussian"])
def test_e_step_matches_a_hand_computed_posterior(likelihood):
    config = MixtureConfig(alpha=0.01, lr=0.05, likelihood=likelihood, temperature=0.1, sigma2=0.4,
                           proposal_lr=1.0)
    stream = switching_stream([1.0, -1.0, 1.0], 20)
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, config)
    checked = 0
    for t in range(1, len(stream) + 1):
        counts = mix.counts.tolist()
        newest, older = windows(stream, t)
        step = mix.step(newest, older)
        if t == 1:
            continue
        include_new = step.created
        expected = hand_posterior(step.losses_before.tolist(), counts, config.alpha, len(newest) * S,
                                  config, include_new)
        assert step.probs.tolist() == pytest.approx(expected, rel=1e-6, abs=1e-12)
        assert float(step.probs.sum()) == pytest.approx(1.0)
        checked += 1
    assert checked == len(stream) - 1


def test_posterior_in_log_space_survives_huge_losses():
    ll = log_likelihood(torch.tensor([1e4, 1e4 + 1.0, float("nan")]), MixtureConfig(likelihood="temperature",
                                                                                 temperature=1.0), 1)
    probs = posterior(ll, torch.tensor([0.5, 0.25, 0.25], dtype=torch.float64))
    expected0 = 0.5 / (0.5 + 0.25 * math.exp(-1.0))
    assert probs.tolist() == pytest.approx([expected0, 1 - expected0, 0.0])


def test_m_step_is_posterior_weighted_sgd_from_pre_update_params():
    stream = switching_stream([1.0, -1.0], 12)
    mix, _ = run(ABA, stream[:12])
    before = [dict(p) for p in mix.components]
    newest, older = windows(stream, 14)
    step = mix.step(newest, older)
    assert not step.created
    for i, p in enumerate(before):
        w = p["w"].clone().requires_grad_(True)
        (g,) = torch.autograd.grad(gain_loss({"w": w}, newest), [w])
        torch.testing.assert_close(mix.components[i]["w"], p["w"] - ABA.lr * float(step.probs[i]) * g)


def test_a_b_a_creates_two_components_and_recalls_a():
    steps_per_task = 40
    stream = switching_stream([1.0, -1.0, 1.0], steps_per_task)
    mix, steps = run(ABA, stream)
    assert sum(s.created for s in steps) == 2
    active = [s.active for s in steps]
    a_index = active[steps_per_task - 5]  # settled on task A near the end of the first third
    b_index = active[2 * steps_per_task - 5]
    assert a_index != b_index
    assert all(a == a_index for a in active[20:steps_per_task])
    assert all(a == a_index for a in active[-25:])  # the return to A reuses A's component
    torch.testing.assert_close(mix.components[a_index]["w"], torch.ones(S), atol=0.02, rtol=0)
    # B's component drifted a little toward A during the B -> A switch (its posterior was ~1).
    torch.testing.assert_close(mix.components[b_index]["w"], -torch.ones(S), atol=0.15, rtol=0)
    assert mix.params_for_planning() is mix.components[a_index]


def test_gaussian_likelihood_equals_the_matching_temperature():
    # -0.5·n·mse/σ² with n = K·S = 8 values and σ² = 0.4 is -mse/0.1.
    stream = switching_stream([1.0, -1.0, 1.0], 20)
    _, st = run(ABA, stream)
    _, sg = run(MixtureConfig(alpha=0.01, lr=0.05, likelihood="gaussian", sigma2=0.4, proposal_lr=1.0), stream)
    assert [s.active for s in st] == [s.active for s in sg]
    for a, b in zip(st, sg):
        torch.testing.assert_close(a.probs, b.probs)


def test_more_em_iterations_run_and_change_the_result():
    stream = switching_stream([1.0, -1.0], 20)
    _, one = run(ABA, stream)
    mix2, two = run(MixtureConfig(**{**ABA.__dict__, "em_iters": 2}), stream)
    assert all(float(s.probs.sum()) == pytest.approx(1.0) for s in two)
    assert any(not torch.allclose(a.probs, b.probs) for a, b in zip(one, two) if a.probs.shape == b.probs.shape)


def test_max_components_caps_the_mixture():
    stream = switching_stream([1.0, -1.0, 0.5, -0.5, 1.0], 20)
    _, free = run(ABA, stream)
    assert max(s.n_components for s in free) > 2
    _, capped = run(MixtureConfig(**{**ABA.__dict__, "max_components": 2}), stream)
    assert max(s.n_components for s in capped) == 2
    assert all(len(s.probs) == s.n_components for s in capped)


def test_a_cap_that_never_binds_changes_nothing():
    """Capping at the count an uncapped run reaches gives the same numbers bit for bit: the cap
    only withholds proposals, and a proposal that is not adopted leaves the step unchanged."""
    stream = switching_stream([1.0, -1.0, 0.5, -0.5, 1.0], 20)
    _, free = run(ABA, stream)
    most = max(s.n_components for s in free)
    _, capped = run(MixtureConfig(**{**ABA.__dict__, "max_components": most}), stream)
    assert [s.active for s in capped] == [s.active for s in free]
    assert all(torch.equal(a.probs, b.probs) and torch.equal(a.losses, b.losses) for a, b in zip(free, capped))
    _, tighter = run(MixtureConfig(**{**ABA.__dict__, "max_components": most - 1}), stream)
    assert max(s.n_components for s in tighter) == most - 1


def test_trial_presets_use_the_working_mixture_and_paper_keeps_the_papers():
    base = dict(env="point", family="switch", schedule="aba", method="mole", seed=0, steps=10)
    full = trial_config(**base, preset="full").mixture
    assert full == WORKING_MIXTURE and full["max_components"] == MAX_COMPONENTS
    assert full["score_window"] == 4 and full["active_rule"] == "posterior"
    assert trial_config(**base, preset="paper").mixture == {}
    assert MixtureConfig() == MixtureConfig(**trial_config(**base, preset="paper").mixture)
    merged = trial_config(**base, preset="full", mixture={"alpha": 2.0}).mixture
    assert merged == {**WORKING_MIXTURE, "alpha": 2.0}
    assert trial_config(**base, preset="full", mixture={"max_components": None}).mixture["max_components"] is None
    merged["alpha"] = 3.0  # a trial's mixture is its own: the preset's stays as defined
    assert trial_config(**base, preset="full").mixture == WORKING_MIXTURE


def test_crp_window_resets_counts():
    stream = switching_stream([1.0], 30)
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, MixtureConfig(**{**ABA.__dict__, "crp_window": 10}))
    sums = []
    for t in range(1, 31):
        mix.step(*windows(stream, t))
        sums.append(float(mix.counts.sum()))
    assert sums[9] == pytest.approx(10.0) and sums[10] == pytest.approx(1.0) and sums[29] == pytest.approx(10.0)


@pytest.mark.parametrize("forget, opened", [("clear", True), ("slide", False)])
def test_a_cleared_crp_opens_near_copies_and_a_sliding_one_does_not(forget, opened):
    # One task throughout, a prior that already fits it, noisy targets: every proposal is the
    # incumbent's equal up to noise. Right after a clear a new task's prior matches the incumbent's,
    # so a proposal that fits a hair better is opened; a sliding window keeps the evidence.
    stream = switching_stream([1.0], 60)
    g = torch.Generator().manual_seed(1)
    noisy = Transitions(stream.obs, stream.action, stream.next_obs + 0.3 * torch.randn(stream.next_obs.shape, generator=g))
    cfg = MixtureConfig(alpha=1.0, lr=0.05, likelihood="temperature", temperature=0.1, proposal_lr=1.0,
                        crp_window=10, crp_forget=forget)
    mix, steps = run(cfg, noisy, prior={"w": torch.ones(S)})
    created = [t for t, s in enumerate(steps) if s.created]  # step t saw t + 1 windows
    if opened:
        assert mix.n_components > 3 and {11, 21, 31, 41, 51} <= set(created)  # the step after each clear
    else:
        assert mix.n_components == 1 and created == []


def test_non_finite_update_is_rolled_back_and_reported():
    stream = switching_stream([1.0, -1.0], 10)
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, MixtureConfig(**{**ABA.__dict__, "lr": 1e39}))
    step = mix.step(*windows(stream, 4))
    assert step.events and "rolled back" in step.events[0]
    torch.testing.assert_close(mix.components[0]["w"], torch.zeros(S))
    for t in range(5, 21):  # the trial goes on
        step = mix.step(*windows(stream, t))
        assert all(torch.isfinite(p["w"]).all() for p in mix.components)


def test_vectorised_matches_the_loop():
    stream = switching_stream([1.0, -1.0, 1.0], 20)
    loop_mix, loop = run(ABA, stream)
    vec_mix, vec = run(MixtureConfig(**{**ABA.__dict__, "vectorize": True}), stream)
    assert [s.active for s in loop] == [s.active for s in vec]
    assert [s.created for s in loop] == [s.created for s in vec]
    for a, b in zip(loop, vec):
        torch.testing.assert_close(a.probs, b.probs)
        torch.testing.assert_close(a.losses, b.losses)
    for p, q in zip(loop_mix.components, vec_mix.components):
        torch.testing.assert_close(p["w"], q["w"])


def mlp_loss(params, batch):
    x = torch.cat([batch.obs, batch.action], dim=-1)
    h = torch.relu(x @ params["w1"] + params["b1"])
    return ((batch.obs + h @ params["w2"] - batch.next_obs) ** 2).mean()


def test_vectorised_matches_the_loop_on_an_mlp():
    g = torch.Generator().manual_seed(3)
    prior = {"w1": torch.randn(4, 16, generator=g) * 0.3, "b1": torch.zeros(16), "w2": torch.randn(16, 2, generator=g) * 0.3}
    stream = switching_stream([1.0, -1.0, 1.0], 15)
    cfg = MixtureConfig(lr=0.1, proposal_lr=0.5, likelihood="temperature", temperature=0.05)
    results = []
    for vectorize in (False, True):
        mix = OnlineMixture(mlp_loss, prior, MixtureConfig(**{**cfg.__dict__, "vectorize": vectorize}))
        results.append((mix, [mix.step(*windows(stream, t)) for t in range(1, 46)]))
    (m1, s1), (m2, s2) = results
    assert max(s.n_components for s in s1) > 1  # the comparison covers several components
    for a, b in zip(s1, s2):
        torch.testing.assert_close(a.probs, b.probs, rtol=1e-4, atol=1e-6)
    for p, q in zip(m1.components, m2.components):
        for k in p:
            torch.testing.assert_close(p[k], q[k], rtol=1e-4, atol=1e-5)


def test_invalid_config_raises():
    with pytest.raises(MoleError, match="likelihood"):
        MixtureConfig(likelihood="laplace")
    with pytest.raises(MoleError):
        MixtureConfig(em_iters=0)
    with pytest.raises(MoleError):
        OnlineMixture(gain_loss, {"w": torch.zeros(S)}).step(switching_stream([1.0], 4)[0:0], switching_stream([1.0], 4))


@pytest.mark.parametrize("setting", ["alpha=nan", "temperature=inf", "sigma2=-1", "lr=nan", "proposal_lr=-0.1",
                                     "crp_window=0", "alpha=0", "crp_forget=fade"])
def test_bad_mixture_settings_are_one_line_errors(setting):
    from mole_cli.online.mixture_config import parse_mixture_settings

    with pytest.raises(MoleError) as info:
        parse_mixture_settings(setting)
    assert setting.split("=")[0] in str(info.value) and "\n" not in str(info.value)


def test_score_window_scores_the_newest_m_and_proposes_from_the_k_before_them():
    m = 1
    config = MixtureConfig(**{**ABA.__dict__, "score_window": m})
    stream = switching_stream([1.0, -1.0], 12)
    mix, _ = run(config, stream[:12])
    comps = [dict(p) for p in mix.components]
    newest, older = windows(stream, 14)
    step = mix.step(newest, older)
    score = newest[K - m:]
    before = Transitions.cat([older, newest[:K - m]])[-K:]
    proposal = {"w": torch.zeros(S) - config.proposal_lr * torch.autograd.functional.jacobian(
        lambda w: gain_loss({"w": w}, before), torch.zeros(S))}
    expected = [float(gain_loss(p, score)) for p in comps] + ([float(gain_loss(proposal, score))] if step.created else [])
    assert step.losses_before.tolist() == pytest.approx(expected, rel=1e-6)
    # The M step still learns from the whole newest window, and the post-update losses are the E step's.
    for i, p in enumerate(comps):
        w = p["w"].clone().requires_grad_(True)
        (g,) = torch.autograd.grad(gain_loss({"w": w}, newest), [w])
        new = p["w"] - config.lr * float(step.probs[i]) * g
        torch.testing.assert_close(mix.components[i]["w"], new)
        assert float(step.losses[i]) == pytest.approx(float(gain_loss({"w": new}, score)), rel=1e-6)


def test_score_window_finds_the_switch_without_the_older_window_lag():
    # With the E step on the whole newest window the proposal learns from data K steps old;
    # scoring only the newest transition lets it learn from the K just before.
    stream = switching_stream([1.0, -1.0, 1.0], 30)
    _, full = run(ABA, stream, k=8)
    _, one = run(MixtureConfig(**{**ABA.__dict__, "score_window": 1}), stream, k=8)
    first = lambda steps: next(t for t, s in enumerate(steps) if s.created)  # noqa: E731
    assert first(one) < first(full)
    assert 30 <= first(one) <= 32


def test_posterior_rule_plans_with_the_map_task():
    stream = switching_stream([1.0, -1.0, 1.0], 20)
    _, steps = run(MixtureConfig(**{**ABA.__dict__, "active_rule": "posterior"}), stream)
    assert all(s.active == int(torch.argmax(s.probs)) for s in steps)
    assert len({s.active for s in steps}) > 1


@pytest.mark.parametrize("setting", ["score_window=0", "active_rule=mean", "proposal_window=0", "proposal_steps=0", "m_steps=0"])
def test_bad_window_and_rule_settings_are_one_line_errors(setting):
    from mole_cli.online.mixture_config import parse_mixture_settings

    with pytest.raises(MoleError) as info:
        parse_mixture_settings(setting)
    assert setting.split("=")[0] in str(info.value) and "\n" not in str(info.value)


def test_score_window_none_is_the_whole_window():
    from mole_cli.online.mixture_config import parse_mixture_settings

    assert parse_mixture_settings("score_window=none,active_rule=posterior") == {
        "score_window": None, "active_rule": "posterior"}


def test_proposal_takes_its_steps_on_its_own_window():
    from mole_cli.learning.functional import sgd_step

    stream = switching_stream([1.0, -1.0], 12)
    config = MixtureConfig(**{**ABA.__dict__, "score_window": 2, "proposal_window": 3, "proposal_steps": 2,
                              "proposal_lr": 0.5})
    mix = OnlineMixture(gain_loss, {"w": torch.full((S,), 0.3)}, config)
    mix.t = 5
    newest, older = windows(stream, 12)
    score, before = mix._windows(newest, older)
    torch.testing.assert_close(score.obs, stream[10:12].obs)
    torch.testing.assert_close(before.obs, stream[7:10].obs)  # the 3 just before the scored 2
    expected = sgd_step(gain_loss, sgd_step(gain_loss, mix.prior, before, 0.5), before, 0.5)
    torch.testing.assert_close(mix._propose(before, [])["w"], expected["w"])
    one = OnlineMixture(gain_loss, mix.prior, MixtureConfig(**{**config.__dict__, "proposal_steps": 1}))
    one.t = 5
    assert not torch.allclose(one._propose(before, [])["w"], expected["w"])


def test_holdout_m_step_learns_only_from_transitions_older_than_the_e_steps_window():
    m = 2
    config = MixtureConfig(**{**ABA.__dict__, "score_window": m, "holdout": True})
    stream = switching_stream([1.0, -1.0], 12)
    mix, _ = run(config, stream[:12])
    comps = [dict(p) for p in mix.components]
    newest, older = windows(stream, 14)
    step = mix.step(newest, older)
    learn, score = newest[:K - m], newest[K - m:]
    for i, p in enumerate(comps):
        w = p["w"].clone().requires_grad_(True)
        (g,) = torch.autograd.grad(gain_loss({"w": w}, learn), [w])
        torch.testing.assert_close(mix.components[i]["w"], p["w"] - config.lr * float(step.probs[i]) * g)
        assert float(step.losses[i]) == pytest.approx(float(gain_loss(mix.components[i], score)), rel=1e-6)
    # What a component learns never comes from a window it is scored on: a gain seen only in
    # the newest m transitions changes no component.
    fresh = switching_stream([1.0, 1.0, -1.0, -1.0], 1)  # the last m have gain -1, the rest fit w = 1
    moved = []
    for holdout in (True, False):
        one = OnlineMixture(gain_loss, {"w": torch.ones(S)}, MixtureConfig(**{**config.__dict__, "holdout": holdout,
                                                                              "max_components": 1}))
        one.step(switching_stream([1.0], 4), switching_stream([1.0], 0))  # t = 0: the window is the prior's
        one.step(fresh, switching_stream([1.0], 4))
        moved.append(not torch.allclose(one.components[0]["w"], torch.ones(S)))
    assert moved == [False, True]


def test_holdout_needs_a_score_window_and_parses_as_a_switch():
    from mole_cli.online.mixture_config import parse_mixture_settings

    assert parse_mixture_settings("score_window=4,holdout=true") == {"score_window": 4, "holdout": True}
    for bad in ("holdout=1", "score_window=4,holdout=maybe"):
        with pytest.raises(MoleError) as info:
            parse_mixture_settings(bad)
        assert "holdout" in str(info.value) and "\n" not in str(info.value)


def test_m_steps_repeat_the_posterior_weighted_step_from_the_updated_parameters():
    stream = switching_stream([1.0, -1.0], 12)
    config = MixtureConfig(**{**ABA.__dict__, "m_steps": 3})
    mix, _ = run(MixtureConfig(**{**ABA.__dict__}), stream[:10])
    mix.config = config
    comps = [dict(p) for p in mix.components]
    newest, older = windows(stream, 12)
    step = mix.step(newest, older)
    for i, p in enumerate(comps):
        w = p["w"].clone()
        for _ in range(3):
            wg = w.clone().requires_grad_(True)
            (g,) = torch.autograd.grad(gain_loss({"w": wg}, newest), [wg])
            w = w - config.lr * float(step.probs[i]) * g
        torch.testing.assert_close(mix.components[i]["w"], w)
    # and one step is the paper's M step, unchanged
    again, _ = run(MixtureConfig(**{**ABA.__dict__, "m_steps": 1}), stream)
    base, _ = run(ABA, stream)
    assert all(torch.equal(a["w"], b["w"]) for a, b in zip(again.components, base.components))


def test_anchored_m_step_starts_a_posterior_share_of_the_way_back_to_the_opening_parameters():
    stream = switching_stream([1.0, -1.0, 1.0], 14)
    config = MixtureConfig(**{**ABA.__dict__, "anchor": 0.5})
    mix, steps = run(config, stream[:30])
    assert mix.n_components >= 2 and len(mix.starts) == mix.n_components
    assert torch.equal(mix.starts[0]["w"], torch.zeros(S))  # the first component's anchor is θ*
    assert not torch.equal(mix.starts[-1]["w"], torch.zeros(S))  # a new one's is its proposal
    comps, starts = [dict(p) for p in mix.components], [dict(p) for p in mix.starts]
    newest, older = windows(stream, 31)
    step = mix.step(newest, older)
    assert not step.created
    for i, (p, a) in enumerate(zip(comps, starts)):
        share = 0.5 * float(step.probs[i])
        w = (a["w"] + (1 - share) * (p["w"] - a["w"])).requires_grad_(True)
        (g,) = torch.autograd.grad(gain_loss({"w": w}, newest), [w])
        torch.testing.assert_close(mix.components[i]["w"], w.detach() - ABA.lr * float(step.probs[i]) * g)


def test_anchor_zero_is_the_papers_m_step_and_parses_as_a_number():
    from mole_cli.online.mixture_config import parse_mixture_settings
    stream = switching_stream([1.0, -1.0, 1.0], 20)
    zero, _ = run(MixtureConfig(**{**ABA.__dict__, "anchor": 0.0}), stream)
    base, _ = run(ABA, stream)
    assert all(torch.equal(a["w"], b["w"]) for a, b in zip(zero.components, base.components))
    anchored, _ = run(MixtureConfig(**{**ABA.__dict__, "anchor": 0.5}), stream)
    assert not torch.equal(anchored.components[0]["w"], base.components[0]["w"])
    assert parse_mixture_settings("anchor=0.25") == {"anchor": 0.25}
    with pytest.raises(MoleError, match=r"mixture anchor must be a number in \[0, 1\]"):
        parse_mixture_settings("anchor=2")

"""The CUSUM change detector (online/change.py) and the mixture's rollback and hold on its alarm."""

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.transitions import Transitions
from mole_cli.online.change import MIN_REFERENCE, CusumDetector
from mole_cli.online.mixture import MixtureConfig, OnlineMixture
from mole_cli.online.mixture_config import parse_mixture_settings

S, K = 2, 8


def chi2_errors(n, scale, seed):
    """Squared standard normals times ``scale``: one value's in-control squared error."""
    return (torch.randn(n, generator=torch.Generator().manual_seed(seed)) ** 2 * scale).tolist()


def test_in_control_errors_rarely_alarm_and_a_jump_is_found_with_its_change_point():
    det = CusumDetector(threshold=20.0, ratio=3.0, rate=0.05)
    errors = [sum(chi2_errors(4, 0.25, seed)) / 4 for seed in range(400)]  # mean of 4 values, mean 0.25
    jumped = [4 * e for e in chi2_errors(60, 0.25, 1000)]
    alarms = [det.update(t, e) for t, e in enumerate(errors)]
    assert not any(alarms)
    found = [det.update(400 + t, e) for t, e in enumerate(jumped)]
    first = next(i for i, a in enumerate(found) if a is not None)
    # A fourfold error adds ½(4·(1 − 1/3) − ln 3) ≈ 0.78 nats a step: about 26 steps to 20 nats.
    assert first < 40
    alarm = found[first]
    assert 395 <= alarm.since <= 401 and alarm.t == 400 + first and alarm.statistic > 20.0


def test_one_outlier_never_raises_an_alarm_alone_and_does_not_move_the_reference():
    det = CusumDetector(threshold=10.0, ratio=4.0, rate=0.1)
    for t in range(MIN_REFERENCE + 5):
        assert det.update(t, 1.0) is None
    assert det.update(100, 1e9) is None and det.statistic == pytest.approx(5.0)  # capped at h / 2
    assert det.reference == 1.0  # a suspected change does not raise its own bar
    assert det.update(101, 1e9) is not None  # a second one does


def test_the_reference_is_the_mean_error_not_the_mean_of_the_small_ones():
    # Errors above the reference make S > 0; leaving them out of the level would bias it low
    # (to about 0.45 for one squared normal) and make every tail value look like a change.
    det = CusumDetector(threshold=20.0, ratio=3.0, rate=0.01)
    for t, e in enumerate(chi2_errors(3000, 1.0, 7)):
        det.update(t, e)
    assert 0.8 < det.level < 1.25


def test_no_test_before_the_reference_has_min_reference_errors():
    det = CusumDetector(threshold=1.0, ratio=2.0, rate=0.5)
    for t in range(MIN_REFERENCE - 1):
        assert det.update(t, 10.0 ** t) is None and det.statistic == 0.0
    assert det.n_level == MIN_REFERENCE - 1


@pytest.mark.parametrize("kwargs, match", [
    (dict(threshold=0.0, ratio=2.0, rate=0.1), "threshold"),
    (dict(threshold=1.0, ratio=1.0, rate=0.1), "ratio"),
    (dict(threshold=1.0, ratio=2.0, rate=0.0), "rate"),
])
def test_bad_detector_settings_raise(kwargs, match):
    with pytest.raises(MoleError, match=match):
        CusumDetector(**kwargs)


@pytest.mark.parametrize("setting", ["detector=bocpd", "cusum_ratio=1", "cusum_threshold=-1", "cusum_rate=2"])
def test_bad_detector_mixture_settings_are_one_line_errors(setting):
    with pytest.raises(MoleError) as err:
        parse_mixture_settings(setting)
    assert "\n" not in str(err.value)


def gain_loss(params, batch):
    return ((batch.obs + batch.action * params["w"] - batch.next_obs) ** 2).mean()


def noisy_switch(gains, steps, noise=0.1, seed=0):
    g = torch.Generator().manual_seed(seed)
    gain = torch.tensor([x for x in gains for _ in range(steps)])
    n = gain.numel()
    action = torch.randint(0, 2, (n, S), generator=g).float() * 2 - 1
    obs = torch.randn(n, S, generator=g)
    return Transitions(obs, action, obs + gain[:, None] * action + noise * torch.randn(n, S, generator=g))


# An incumbent that adapts fast (β 0.3 on a unit-curvature loss) and a CRP that needs strong
# evidence: without a detector the first component simply learns the second task.
FAST = dict(alpha=1e-3, lr=0.3, sigma2=0.05, proposal_lr=0.5, proposal_steps=3)


def run(config, stream):
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, config)
    steps = [mix.step(stream[max(0, t - K):t], stream[max(0, t - 2 * K):max(0, t - K)])
             for t in range(1, len(stream) + 1)]
    return mix, steps


def test_without_a_detector_the_fast_incumbent_takes_the_new_task_over():
    mix, _ = run(MixtureConfig(**FAST), noisy_switch([1.0, -1.0], 150))
    assert mix.n_components == 1 and float(mix.components[0]["w"].mean()) < -0.8


def test_an_alarm_rolls_the_incumbent_back_and_holds_it_so_the_new_task_gets_its_own_component():
    mix, steps = run(MixtureConfig(**FAST, detector="cusum", cusum_threshold=10.0, cusum_ratio=4.0),
                     noisy_switch([1.0, -1.0], 150))
    alarms = [(i, e) for i, s in enumerate(steps) for e in s.events if "change detected" in e]
    assert alarms, "no change detected"
    t, text = alarms[0]
    assert 150 <= t < 165 and "component 0 rolled back" in text
    assert mix.n_components == 2
    assert float(mix.components[0]["w"].mean()) > 0.8  # still the first task's gain
    assert float(mix.components[1]["w"].mean()) < -0.8
    assert all(s.active == 1 for s in steps[200:])


def test_a_held_component_keeps_its_rolled_back_parameters_until_the_hold_ends():
    config = MixtureConfig(**FAST, detector="cusum", cusum_threshold=10.0, cusum_ratio=4.0)
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, config)
    stream = noisy_switch([1.0, -1.0], 150)
    seen = []
    for t in range(1, len(stream) + 1):
        step = mix.step(stream[max(0, t - K):t], stream[max(0, t - 2 * K):max(0, t - K)])
        seen.append((mix._held, mix.components[0]["w"].clone(), step.events))
    start = next(i for i, (_, _, ev) in enumerate(seen) if any("change detected" in e for e in ev))
    until = int(seen[start][2][0].split("until step ")[1])
    assert until == start + K  # one window from the alarm
    for i in range(start, until):  # step i runs at mixture time i
        assert seen[i][0] == 0
        torch.testing.assert_close(seen[i][1], seen[start][1])
    assert seen[until][0] is None


@pytest.mark.parametrize("relative", [False, True])
def test_the_detector_sees_the_planning_components_error_on_the_newest_transition(relative):
    # With cusum_relative it is divided by the prior θ*'s error on the same transition.
    config = MixtureConfig(**FAST, detector="cusum", cusum_relative=relative)
    stream = noisy_switch([1.0], 20)
    mix = OnlineMixture(gain_loss, {"w": torch.zeros(S)}, config)
    mix.step(stream[0:1], stream[0:0])
    active = mix.components[mix.active]
    mix.step(stream[0:2], stream[0:0])
    last = stream[1:2]
    expected = float(gain_loss(active, last))
    if relative:
        expected /= float(gain_loss({"w": torch.zeros(S)}, last))
    assert mix.detector.level == pytest.approx(expected, rel=1e-6)


def test_cusum_relative_parses_as_a_switch():
    assert parse_mixture_settings("detector=cusum,cusum_relative=true") == {"detector": "cusum", "cusum_relative": True}
    with pytest.raises(MoleError, match="true or false"):
        parse_mixture_settings("cusum_relative=maybe")


def test_the_alarm_onset_is_the_run_of_large_errors_that_raised_it():
    det = CusumDetector(threshold=20.0, ratio=3.0, rate=0.05)
    for t, e in enumerate(chi2_errors(400, 0.25, 3)):
        det.update(t, e)
    alarm = next(a for t in range(400, 460) if (a := det.update(t, 25.0)) is not None)
    assert alarm.onset == 400 and alarm.since <= alarm.onset  # a 100-fold error is above break-even at once


AFTER_CHANGE = dict(FAST, detector="cusum", cusum_threshold=10.0, cusum_ratio=4.0, score_window=2,
                    active_rule="posterior")


@pytest.mark.parametrize("adapt_from_change", [False, True])
def test_a_component_opened_after_an_alarm_learns_from_the_change_on(adapt_from_change):
    # The proposal adapts on a window older than the E step's, so just after an alarm it is fitted
    # on the old task; opened anyway (it beats the held incumbent a little), it learns on a window
    # still holding old-task transitions and a cascade of proposals opens before one fits.
    config = MixtureConfig(**AFTER_CHANGE, adapt_from_change=adapt_from_change)
    mix, steps = run(config, noisy_switch([1.0, -1.0, 1.0, -1.0], 150))
    if not adapt_from_change:
        assert mix.n_components > 3
        return
    assert mix.n_components == 2  # one per task, and each recalled
    assert float(mix.components[0]["w"].mean()) > 0.9 and float(mix.components[1]["w"].mean()) < -0.9
    created = [i for i, s in enumerate(steps) if s.created]
    assert len(created) == 1 and 150 <= created[0] < 155
    assert float(steps[created[0]].losses[1]) < float(steps[created[0]].losses_before[1])
    assert [s.active for s in steps[170:300]] == [1] * 130 and [s.active for s in steps[470:]] == [1] * 130


def test_adapt_from_change_needs_a_detector_and_parses_as_a_switch():
    assert parse_mixture_settings("detector=cusum,adapt_from_change=1") == {"detector": "cusum", "adapt_from_change": True}
    with pytest.raises(MoleError, match="needs a detector") as err:
        parse_mixture_settings("adapt_from_change=true")
    assert "\n" not in str(err.value)


def test_a_named_mixture_expands_to_its_settings_and_later_pairs_override_them():
    from mole_cli.online.mixture_config import NAMED_MIXTURES

    detecting = parse_mixture_settings("detecting")
    assert detecting == parse_mixture_settings(NAMED_MIXTURES["detecting"])
    assert detecting["detector"] == "cusum" and detecting["adapt_from_change"] is True
    assert parse_mixture_settings("detecting,sigma2=2") == {**detecting, "sigma2": 2.0}
    with pytest.raises(MoleError, match="named mixture: detecting") as err:
        parse_mixture_settings("detector")
    assert "\n" not in str(err.value)


def test_a_mixture_setting_given_twice_is_refused_and_a_named_mixture_may_be_overridden():
    with pytest.raises(MoleError, match="temperature is given more than once"):
        parse_mixture_settings("temperature=0.1,temperature=0.2")
    from mole_cli.online.mixture_config import NAMED_MIXTURES

    name = next(iter(NAMED_MIXTURES))
    key = next(iter(parse_mixture_settings(NAMED_MIXTURES[name])))
    value = parse_mixture_settings(f"{name},{key}={parse_mixture_settings(NAMED_MIXTURES[name])[key]}")[key]
    assert value == parse_mixture_settings(NAMED_MIXTURES[name])[key]

"""The CRP prior (paper Sec. 4.2) and its count bookkeeping."""

import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.online.crp import COUNT_FLOOR, CRPCounts, crp_prior


def test_prior_matches_the_formula_and_sums_to_one():
    counts = torch.tensor([2.0, 1.5, 0.5], dtype=torch.float64)  # t - 1 = 4 past steps
    prior = crp_prior(counts, alpha=0.5, t=5)
    expected = torch.tensor([2.0, 1.5, 0.5, 0.5], dtype=torch.float64) / 4.5
    torch.testing.assert_close(prior, expected)
    assert float(prior.sum()) == pytest.approx(1.0)
    assert float(prior[-1]) == pytest.approx(0.5 / (5 - 1 + 0.5))


def test_default_t_is_the_summed_counts():
    counts = torch.tensor([3.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(crp_prior(counts, 1.0), crp_prior(counts, 1.0, t=5))
    torch.testing.assert_close(crp_prior(counts, 1.0), torch.tensor([0.6, 0.2, 0.2], dtype=torch.float64))


def test_prior_is_normalised_when_counts_do_not_sum_to_t_minus_one():
    prior = crp_prior(torch.tensor([1.0, 1.0]), alpha=1.0, t=10)
    assert float(prior.sum()) == pytest.approx(1.0)
    torch.testing.assert_close(prior, torch.full((3,), 1 / 3))


@pytest.mark.parametrize("bad", [dict(alpha=0.0), dict(alpha=1.0, t=0)])
def test_invalid_arguments_raise(bad):
    with pytest.raises(MoleError):
        crp_prior(torch.ones(2), **bad)


def test_counts_accumulate_posteriors_and_grow():
    crp = CRPCounts(alpha=1.0)
    crp.record(torch.tensor([1.0]))
    crp.record(torch.tensor([0.25, 0.75]))  # a component created at this step
    crp.record(torch.tensor([0.5, 0.5]))
    torch.testing.assert_close(crp.counts, torch.tensor([1.75, 1.25], dtype=torch.float64))
    assert float(crp.counts.sum()) == pytest.approx(3.0)  # = t - 1 at step 4
    torch.testing.assert_close(crp.prior(), torch.tensor([1.75, 1.25, 1.0], dtype=torch.float64) / 4)
    torch.testing.assert_close(crp.prior(include_new=False), torch.tensor([1.75, 1.25], dtype=torch.float64) / 3)
    with pytest.raises(MoleError):
        crp.record(torch.tensor([1.0]))  # fewer entries than components


def test_window_clears_counts_every_w_steps():
    crp = CRPCounts(alpha=1.0, window=3)
    for _ in range(3):
        crp.record(torch.tensor([0.5, 0.5]))
    assert float(crp.counts.sum()) == pytest.approx(3.0)
    crp.record(torch.tensor([0.9, 0.1]))  # the 4th step starts a new window
    torch.testing.assert_close(crp.counts, torch.tensor([0.9, 0.1], dtype=torch.float64))
    for _ in range(2):
        crp.record(torch.tensor([0.9, 0.1]))
    assert float(crp.counts.sum()) == pytest.approx(3.0)


def test_a_zero_count_keeps_a_small_positive_prior():
    crp = CRPCounts(alpha=1.0)
    crp.record(torch.tensor([1.0, 0.0]))
    prior = crp.prior()
    assert 0 < float(prior[1]) <= COUNT_FLOOR


def test_sliding_window_sums_the_last_w_posteriors():
    crp = CRPCounts(alpha=1.0, window=3, forget="slide")
    crp.record(torch.tensor([1.0]))
    crp.record(torch.tensor([0.5, 0.5]))  # a component created at this step
    crp.record(torch.tensor([0.0, 1.0]))
    crp.record(torch.tensor([0.0, 1.0]))  # the first step leaves the window
    torch.testing.assert_close(crp.counts, torch.tensor([0.5, 2.5], dtype=torch.float64))
    for _ in range(3):
        crp.record(torch.tensor([0.0, 1.0]))
    torch.testing.assert_close(crp.counts, torch.tensor([0.0, 3.0], dtype=torch.float64))
    # Unlike a clear, the window never starts empty: the new task keeps prior α / (W + α).
    assert float(crp.prior()[-1]) == pytest.approx(1.0 / 4.0)
    with pytest.raises(MoleError, match="slide"):
        CRPCounts(alpha=1.0, window=3, forget="fade")

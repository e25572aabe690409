"""report.intervals: bootstrap intervals of mean differences, paired over seeds."""

import numpy as np
import pandas as pd

from mole_cli.report import results as report
from mole_cli.report.intervals import bootstrap_mean, difference
from mole_cli.stages.sweep_results import write_results


def test_constant_values_give_a_point_interval():
    iv = bootstrap_mean(np.full(5, 3.0))
    assert (iv.mean, iv.lo, iv.hi, iv.n) == (3.0, 3.0, 3.0, 5)


def test_interval_covers_the_mean_and_is_reproducible():
    x = np.random.default_rng(1).normal(10, 2, size=20)
    a, b = bootstrap_mean(x), bootstrap_mean(x)
    assert a.lo < x.mean() < a.hi and a == b
    assert 0.5 < a.hi - a.lo < 3.0  # about 2·1.96·2/√20 = 1.75


def test_pairing_removes_the_shared_seed_noise():
    # Seeds differ by hundreds; method a is exactly 1 above b on every seed.
    base = {s: 100.0 * s for s in range(5)}
    a = {s: v + 1.0 for s, v in base.items()}
    paired = difference(a, base)
    assert paired.paired and paired.lo == paired.hi == 1.0 and paired.excludes_zero_above()
    unpaired = difference({s + 10: v for s, v in a.items()}, base)  # no shared seeds
    assert not unpaired.paired and unpaired.lo < 0 < unpaired.hi and not unpaired.excludes_zero_above()


def test_best_claim_needs_an_interval_above_zero(tmp_path):
    def write(mole):
        rows = []
        for method, rets in {"mole": mole, "kshot": [100, 200, 300], "continued": [0, 0, 0], "mbrl": [0, 0, 0],
                             "mbrl-online": [0, 0, 0]}.items():
            for seed, r in enumerate(rets):
                rows.append(dict(env="cheetah", family="malfunction", schedule="sign-negative", method=method,
                                 seed=seed, steps=10, **{"return": float(r)}, segment_returns=[float(r)],
                                 segment_tasks=["sign-negative"], n_components=1, components_created=0,
                                 matching_accuracy=1.0, upright=1.0, first_flip=-1, final_x=1.0, wall_s=1.0,
                                 run_dir="x"))
        df = pd.DataFrame(rows)
        write_results(df, tmp_path / "r.parquet")
        return pd.read_parquet(tmp_path / "r.parquet")

    # Higher mean (+10) but one seed below kshot: the interval reaches below zero -> no.
    assert report.best_claim(write([150, 190, 290]), "sign-negative", "x")[1] == "**no**"
    # Above kshot on every seed, by 5-20: yes.
    claim = report.best_claim(write([105, 210, 320]), "sign-negative", "x")
    assert claim[1] == "yes" and "MOLe − kshot = 12 [5, 20] (paired, n = 3)" in claim[2]

"""The inner-step ablation (mole_cli.diagnostics.inner_step) on a small analytic-task run."""

import pytest

from mole_cli.config import meta_train_config
from mole_cli.diagnostics.inner_step import _parse, ablation
from mole_cli.errors import MoleError
from mole_cli.stages.metatrain import meta_train

QUICK = dict(iterations=2, epochs=2, steps_per_iteration=96, tasks_per_iteration=4, k=8, m=8)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ablation") / "point"
    meta_train(meta_train_config("point", "switch", "test", **QUICK), out)
    return out


def test_settings_parse_the_step_the_inner_clip_the_support_and_the_window():
    assert _parse("0.01") == (0.01, None, None, None, None, "before")
    assert _parse("learned:0.1:clip3@64/16") == (0.1, "tensor", 3.0, 64, 16, "before")
    assert _parse("units:0.03:apart") == (0.03, "units", None, None, None, "apart")
    assert _parse("0.03:clip0.5@32") == (0.03, None, 0.5, 32, 32, "before")
    assert _parse("0.03:apart:clip3") == _parse("0.03:clip3:apart") == (0.03, None, 3.0, None, None, "apart")
    for bad, match in (("0.01:clipx", "bad inner clip"), ("0.01:clip0", "inner clip must be > 0"),
                       ("fast", "bad inner-step setting"), ("0.01@x", "bad window"),
                       ("0.01:near", "unknown option 'near'.*valid choices: clipNUMBER, apart")):
        with pytest.raises(MoleError, match=match):
            _parse(bad)


def test_a_prior_trained_on_supports_apart_is_another_prior_measured_on_both_placements(run):
    before, apart = ablation(run, 2, ["0.1", "0.1:apart"], epochs=2, n_windows=32)
    assert (before["support"], apart["support"]) == ("before", "apart")
    # The same held-out windows of each placement for both; only the prior differs.
    assert before["plain_post"] == apart["plain_post"] and before["apart_plain_post"] == apart["apart_plain_post"]
    assert before["post"] != apart["post"] and before["apart_post"] != apart["apart_post"]
    assert before["apart_plain_pre"] != before["plain_pre"]  # other windows
    assert apart["apart_vs_plain"] == pytest.approx(apart["apart_post"] / apart["apart_plain_post"])


def test_a_clipped_inner_step_trains_another_prior_from_the_same_start(run):
    other = run / "data" / "val-iter01.parquet"
    rows = ablation(run, 2, ["0.1", "0.1:clip0.001"], epochs=2, n_windows=32, prior_init="plain", max_grad_norm=0.5,
                    rollouts=other)
    free, clipped = rows
    assert free["held_plain_post"] == clipped["held_plain_post"] and free["held_post"] != clipped["held_post"]
    assert free["held_vs_plain"] == pytest.approx(free["held_post"] / free["held_plain_post"])
    assert (free["inner_clip"], clipped["inner_clip"]) == (0.0, 0.001)
    assert free["eval_clip"] == clipped["eval_clip"] == 0.5 and free["prior_init"] == "plain"
    # The same windows and the same plain model for every setting; only the prior differs.
    assert free["plain_post"] == clipped["plain_post"]
    assert free["post"] != clipped["post"]
    again = ablation(run, 2, ["0.1:clip0.001"], epochs=2, n_windows=32, prior_init="plain", max_grad_norm=0.5)
    assert again[0]["post"] == clipped["post"]  # seeded: the same numbers


def test_bad_settings_are_refused_before_any_training(run):
    with pytest.raises(MoleError, match="unknown prior init 'zero'; valid choices: plain, random"):
        ablation(run, 2, ["0.1"], epochs=1, prior_init="zero")
    with pytest.raises(MoleError, match="bad inner clip"):
        ablation(run, 2, ["0.1", "0.1:clipz"], epochs=1)
    with pytest.raises(MoleError, match="--rollouts .* is not a file"):
        ablation(run, 2, ["0.1"], epochs=1, rollouts=run / "missing.parquet")

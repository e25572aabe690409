"""mole_cli.report.results: each claim's verdict follows its stated rule, from results.parquet alone."""

import json

import pandas as pd
import pytest

from mole_cli.report import results as report
from mole_cli.stages.sweep_results import write_results

ALT = ["normal", "sign-negative", "normal", "sign-negative"]


def _rows(schedule, returns, segments=None, tasks=None, upright=1.0, accuracy=0.95, comps=2):
    rows = []
    for method, ret in returns.items():
        for seed, r in enumerate(ret):
            seg = segments[method] if segments else [r]
            rows.append(dict(env="cheetah", family="malfunction", schedule=schedule, method=method, seed=seed,
                             steps=2000, **{"return": float(r)}, segment_returns=[float(x) for x in seg],
                             segment_tasks=tasks or [schedule], n_components=comps if method == "mole" else 1,
                             components_created=comps - 1 if method == "mole" else 0,
                             matching_accuracy=accuracy if method == "mole" else float("nan"),
                             upright=upright, first_flip=-1 if upright == 1.0 else 50, final_x=10.0, wall_s=1.0, run_dir=f"trials/{schedule}-{method}-s{seed}"))
    return rows


def _write(root, rows):
    out = root / "cheetah-malfunction"
    out.mkdir(parents=True)
    write_results(pd.DataFrame(rows), out / "results.parquet")


def _lines(root):
    lines = []
    report.main(root, emit=lines.append)
    return "\n".join(lines)


def _claim(text, start):
    return next(line for line in text.splitlines() if line.startswith(f"| {start}"))


def test_nothing_run_says_not_run(tmp_path):
    text = _lines(tmp_path)
    assert "- cheetah-slopes: not run yet" in text and "- appendix: not run yet" in text
    assert _claim(text, "Malfunction claims").endswith("| not run |  |")
    assert "## Caveats" not in text


def test_malfunction_verdicts_follow_the_rules(tmp_path):
    good = {"mole": [100, 110, 120], "kshot": [0, 10, 20], "continued": [50, 60, 70], "mbrl": [-5, 0, 5],
            "mbrl-online": [20, 30, 40]}
    seg = {m: [200.0, -50.0, 150.0, -40.0] for m in good}
    seg["continued"] = [200.0, -50.0, 100.0, -60.0]  # deteriorates
    rows = _rows("sign-negative", {**good, "continued": [130, 140, 150]})
    rows += _rows("alternate500", good, seg, ALT)
    _write(tmp_path, rows)
    text = _lines(tmp_path)
    assert "| yes |" in _claim(text, "Malfunction, sign-negative: continued does well")
    assert "| yes |" in _claim(text, "Malfunction, alternate500: continued deteriorates")
    assert "| yes |" in _claim(text, "Malfunction, alternate500: kshot insufficient")
    best = _claim(text, "Malfunction, alternate500: MOLe best")
    assert "| yes |" in best and "MOLe − continued = 50" in best
    assert "| yes |" in _claim(text, "Malfunction, alternate500: MOLe's posterior")
    assert _claim(text, "Malfunction, alternate100").endswith("| not run |  |")


def test_after_the_switch_claim_judges_only_the_segments_after_the_first(tmp_path):
    """MOLe first overall on the strength of segment 0 alone is not MOLe first once the task changed."""
    totals = {"mole": [300, 310, 320], "kshot": [0, 10, 20], "continued": [50, 60, 70], "mbrl": [-5, 0, 5],
              "mbrl-online": [20, 30, 40]}
    rows = []
    for method, rets in totals.items():
        for seed, r in enumerate(rets):
            after = -30.0 if method == "mole" else 10.0 + seed  # MOLe worst after the switch
            one = _rows("alternate500", {method: [r]}, {method: [r - 3 * after, after, after, after]}, ALT)[0]
            rows.append({**one, "seed": seed, "run_dir": f"trials/alternate500-{method}-s{seed}"})
    _write(tmp_path, rows)
    text = _lines(tmp_path)
    assert "| yes |" in _claim(text, "Malfunction, alternate500: MOLe best (rule")
    after = _claim(text, "Malfunction, alternate500: MOLe best after the first switch")
    assert "| **no** |" in after and "mole -90" in after and "MOLe − kshot = -123" in after
    assert "| after the first switch |" in text  # the tables' column


def test_failed_claims_and_flipped_robots_are_reported(tmp_path):
    bad = {"mole": [0, 10, 20], "kshot": [30, 40, 50], "continued": [-100, -90, -80], "mbrl": [60, 70, 80],
           "mbrl-online": [90, 100, 110]}
    seg = {m: [10.0, -50.0, 20.0, -40.0] for m in bad}
    rows = _rows("sign-negative", bad) + _rows("alternate500", bad, seg, ALT, upright=0.2, accuracy=0.6, comps=3)
    _write(tmp_path, rows)
    text = _lines(tmp_path)
    sn = _claim(text, "Malfunction, sign-negative: continued does well")
    assert "| **no** |" in sn and "continued ranks 5 of 5" in sn
    assert "| **no** |" in _claim(text, "Malfunction, alternate500: continued deteriorates")
    assert "| **no** |" in _claim(text, "Malfunction, alternate500: kshot insufficient")
    assert "| **no** |" in _claim(text, "Malfunction, alternate500: MOLe best")
    recall = _claim(text, "Malfunction, alternate500: MOLe's posterior")
    assert "| **no** |" in recall and "matching accuracy 0.60" in recall
    caveat = next(line for line in text.splitlines() if line.startswith("- cheetah-malfunction / alternate500"))
    assert "upright on only 20% of steps" in caveat
    assert "first flips at step 50-50 (median 50) and ends 10.0-10.0 m" in caveat
    assert "sign-negative: the robot" not in text  # upright there: no caveat


@pytest.mark.parametrize("first,last,expected", [([10, 20, 30], [40, 50, 60], "yes"), ([40, 50, 60], [10, 20, 30], "**no**"),
                                                  ([10, 20, 30], [0, 60, 30], "**no**")])  # higher mean, interval spans 0
def test_appendix_rule_compares_first_and_last_checkpoint(tmp_path, first, last, expected):
    for it, vals in (("00", first), ("11", last)):
        out = tmp_path / "appendix" / f"cheetah-malfunction-iter{it}"
        out.mkdir(parents=True)
        rows = _rows("alternate500", {"mole": vals})
        write_results(pd.DataFrame(rows), out / "results.parquet")
    text = _lines(tmp_path)
    assert f"| {expected} |" in _claim(text, "Appendix (cheetah-malfunction, alternate500)")
    assert f"mole: iter 00 {sum(first) // 3}, iter 11 {sum(last) // 3}, last − first = " in text


def test_appendix_claim_names_a_mixture_other_than_the_main_runs(tmp_path):
    _write(tmp_path, _rows("alternate500", {"mole": [1, 2, 3]}))
    main_mix = {"max_components": 5, "score_window": 4}
    (tmp_path / "cheetah-malfunction" / "provenance.json").write_text(json.dumps({"config": json.dumps({"mixture": main_mix})}))
    for it in ("00", "11"):
        out = tmp_path / "appendix" / f"cheetah-malfunction-iter{it}"
        out.mkdir(parents=True)
        write_results(pd.DataFrame(_rows("alternate500", {"mole": [10, 20, 30]})), out / "results.parquet")
        (out / "provenance.json").write_text(json.dumps({"config": json.dumps({"mixture": {"max_components": 5, "score_window": None}})}))
    claim = _claim(_lines(tmp_path), "Appendix (cheetah-malfunction, alternate500)")
    assert "MOLe's mixture here, not the main runs': max_components=5, score_window=None" in claim
    (tmp_path / "cheetah-malfunction" / "provenance.json").write_text(
        json.dumps({"config": json.dumps({"mixture": {"max_components": 5, "score_window": None}})}))
    assert "mixture here" not in _claim(_lines(tmp_path), "Appendix (cheetah-malfunction, alternate500)")


def test_status_reads_the_kept_provenance_when_trial_dirs_are_gone(tmp_path):
    # reproduce.sh publishes results.parquet beside provenance.json; the trial dirs need not exist.
    _write(tmp_path, _rows("sign-negative", {"mole": [1, 2, 3]}))
    (tmp_path / "cheetah-malfunction" / "provenance.json").write_text(
        '{"config": {"prior": "runs/priors-paper/cheetah-malfunction/prior.safetensors", "precision": "bf16"}}')
    status = next(line for line in _lines(tmp_path).splitlines() if line.startswith("- cheetah-malfunction:"))
    assert "prior `cheetah-malfunction/prior.safetensors`, planner bf16" in status and "CPU" not in status


def test_the_terrain_status_says_how_its_trials_observed_heights(tmp_path):
    out = tmp_path / "cheetah-slopes"
    out.mkdir(parents=True)
    rows = pd.DataFrame(_rows("hill", {"mole": [1, 2, 3]}))
    for heights, text in ((None, "heights world"), ("ground", "heights ground")):  # no column: older files, world
        write_results(rows if heights is None else rows.assign(heights=heights), out / "results.parquet")
        status = next(line for line in _lines(tmp_path).splitlines() if line.startswith("- cheetah-slopes:"))
        assert text in status, status
    _write(tmp_path, [dict(r, heights="world") for r in _rows("sign-negative", {"mole": [1, 2, 3]})])
    status = next(line for line in _lines(tmp_path).splitlines() if line.startswith("- cheetah-malfunction:"))
    assert "heights" not in status  # flat ground: the two are the same


def test_status_gives_one_seed_count_or_the_range_when_methods_differ(tmp_path):
    _write(tmp_path, _rows("sign-negative", {"mole": [1, 2, 3], "continued": [1, 2, 3]}))
    status = next(line for line in _lines(tmp_path).splitlines() if line.startswith("- cheetah-malfunction:"))
    assert "(sign-negative; 3 seeds; 2000 steps)" in status
    (tmp_path / "cheetah-malfunction" / "results.parquet").unlink()
    (tmp_path / "cheetah-malfunction").rmdir()
    _write(tmp_path, _rows("sign-negative", {"mole": [1, 2, 3, 4, 5], "continued": [1, 2, 3]}))
    assert "(sign-negative; 3–5 seeds; 2000 steps)" in _lines(tmp_path)


def test_status_names_the_cpu_the_trials_ran_on(tmp_path):
    _write(tmp_path, _rows("sign-negative", {"mole": [1, 2, 3]}))
    (tmp_path / "cheetah-malfunction" / "provenance.json").write_text(
        '{"config": {"prior": "p/prior.safetensors", "precision": "fp32"}, "cpu": "Some CPU with AMX-BF16"}')
    assert "planner fp32, CPU Some CPU with AMX-BF16" in _lines(tmp_path)


def test_hand_written_notes_come_last_and_marked(tmp_path):
    assert "## Notes" not in _lines(tmp_path)
    (tmp_path / "NOTES.md").write_text("The crawler turns away from +x.\n")
    text = _lines(tmp_path)
    assert text.rstrip().endswith("not generated)\n\nThe crawler turns away from +x.")
    assert text.index("## Claims") < text.index("## Notes")


def _crawler(root, schedule, tasks, segs):
    rows = []
    for method, seg in segs.items():
        for seed in range(3):
            rows.append(dict(env="crawler", family="cripple", schedule=schedule, method=method, seed=seed, steps=2000,
                             **{"return": float(sum(seg))}, segment_returns=[float(x) for x in seg],
                             segment_tasks=tasks, n_components=1, components_created=0,
                             matching_accuracy=float("nan"), upright=1.0, first_flip=-1, final_x=1.0, wall_s=1.0,
                             run_dir=f"trials/{schedule}-{method}-s{seed}"))
    return rows


@pytest.mark.parametrize("cont_last, mole_last, expected", [(-20.0, -21.0, "**no**"), (-40.0, -21.0, "yes"),
                                                            (40.0, 100.0, "yes"), (60.0, 100.0, "**no**")])
def test_walk_turn_far_lower_is_a_margin_that_works_for_negative_returns(tmp_path, cont_last, mole_last, expected):
    wtc = ["normal", "turn", "crippled", "normal"]
    rows = _crawler(tmp_path, "crippled", ["crippled"], {m: [1.0] for m in report.METHODS})
    rows += _crawler(tmp_path, "walk-turn-cripple", wtc, {"continued": [12.0, 0.0, 0.0, cont_last],
                                                          "mole": [12.5, 0.0, 0.0, mole_last]})
    out = tmp_path / "crawler-cripple"
    out.mkdir()
    write_results(pd.DataFrame(rows), out / "results.parquet")
    assert f"| {expected} |" in _claim(_lines(tmp_path), "Crawler, walk-turn-cripple")


@pytest.mark.parametrize("normal_segs, expected", [([12.0, -23.0], "yes"), ([12.0, 30.0], "**no**"),
                                                   ([12.0, 5.0, 3.0], "yes"), ([12.0, 5.0, 13.0], "**no**")])
def test_continued_forgetting_uses_every_later_normal_period(tmp_path, normal_segs, expected):
    tasks = [t for n in normal_segs for t in ("normal", "crippled")]
    seg = [x for n in normal_segs for x in (n, 0.0)]
    rows = _crawler(tmp_path, "crippled", ["crippled"], {m: [1.0] for m in report.METHODS})
    rows += _crawler(tmp_path, "alternate500", tasks, {"continued": seg, "mole": seg})
    out = tmp_path / "crawler-cripple"
    out.mkdir()
    write_results(pd.DataFrame(rows), out / "results.parquet")
    assert f"| {expected} |" in _claim(_lines(tmp_path), "Crawler, alternate500: continued worse")


def test_ablation_table_and_deviations_section(tmp_path):
    import json

    ours = {"mole": [100, 110, 120], "kshot": [90, 100, 110], "continued": [50, 60, 70], "mbrl": [0, 0, 0],
            "mbrl-online": [10, 10, 10]}
    paper = {m: [r - 20 for r in v] for m, v in ours.items()}  # ours is 20 above on every seed
    _write(tmp_path, _rows("alternate500", ours, {m: [1.0] * 4 for m in ours}, ALT))
    abl = tmp_path / "ablation" / "cheetah-malfunction"
    abl.mkdir(parents=True)
    write_results(pd.DataFrame(_rows("alternate500", paper, {m: [1.0] * 4 for m in ours}, ALT)),
                  abl / "results.parquet")
    (abl / "compare.json").write_text(json.dumps({"preset": "paper", "precision": "bf16",
                                                  "settings": {"lr": 0.01, "k": 16, "planner": None}}))
    (tmp_path / "DEVIATIONS.md").write_text("| what | paper | here |\n|---|---|---|\n| rate | 20 | 100 |\n")
    text = _lines(tmp_path)
    assert "## Ablation: the paper's run-time settings against ours" in text
    assert "paper-literal: preset paper, precision bf16, lr 0.01, k 16." in text
    row = _claim(text, "cheetah-malfunction | alternate500 | mole |")
    assert "90 ± 10 (1.00) | 110 ± 10 (1.00) | 20 [20, 20] (paired, n = 3)" in row
    assert "## Deviations from the paper" in text and "| rate | 20 | 100 |" in text


def test_ablation_settings_name_the_families_where_they_differ():
    same = {"preset": "paper", "k": 16}
    text = report.settings_text({"cheetah-malfunction": {**same, "precision": "bf16"},
                                 "cheetah-slopes": {**same, "precision": "bf16"},
                                 "crawler-cripple": {**same, "precision": "fp32"}})
    assert text == "preset paper, k 16, precision bf16 (cheetah-malfunction, cheetah-slopes) / fp32 (crawler-cripple)"
    assert report.settings_text({"cheetah-slopes": same}) == "preset paper, k 16"


def test_rows_below_the_upright_target_get_a_caveat(tmp_path):
    rows = _rows("sign-negative", {m: [1, 2, 3] for m in ("mole", "kshot", "continued", "mbrl", "mbrl-online")},
                 upright=0.8)
    _write(tmp_path, rows)
    text = _lines(tmp_path)
    assert "cheetah-malfunction / sign-negative: upright below 90% of steps for mole 0.80" in text


def test_a_caveat_times_the_first_flips_against_the_schedules_switches(tmp_path):
    rows = _rows("alternate500", {m: [1, 2, 3] for m in ("mole", "kshot", "continued", "mbrl", "mbrl-online")},
                 {m: [1.0] * 4 for m in ("mole", "kshot", "continued", "mbrl", "mbrl-online")}, ALT, upright=0.5)
    # alternate500 switches at 500, 1000, 1500: flips 40 and 560 steps after one, one in segment 0, one never
    for r, flip in zip(rows, [540, 1040, 1560, 1060, 200, -1] + [540] * 9):
        r["first_flip"] = flip
    _write(tmp_path, rows)
    text = _lines(tmp_path)
    line = next(x for x in text.splitlines() if x.startswith("- cheetah-malfunction / alternate500"))
    # tasks are counted by name (segment 0's flip is a normal one too); segment 0's is after no switch
    assert ("Of its 15 trials 14 flip, first 11 in a sign-negative segment, 3 in a normal segment; 13 within 100 "
            "steps after a switch") in line
    assert "(median 40 steps after it): most flips follow a switch." in line


def test_flips_after_switches_counts_by_segment_and_time_since_the_switch():
    from mole_cli.report.analysis import flips_after_switches

    f = flips_after_switches([-1, 10, 120, 150, 399], [0, 100, 300], ["a", "b", "a"])
    assert f == {"trials": 5, "flipped": 4, "by_task": {"a": 2, "b": 2}, "after_switch": 3,
                 "median_since": 50.0}


def _main_and_variant(root):
    """Main alternate500 runs of every method and a MOLe variant (`score_window=4`) on the same seeds;
    returns the variant's folder."""
    main = {"mole": [100, 110, 120], "kshot": [130, 140, 150], "continued": [90, 100, 110], "mbrl": [0, 0, 0],
            "mbrl-online": [0, 0, 0]}
    _write(root, _rows("alternate500", main, {m: [1.0] * 4 for m in main}, ALT))
    var = root / "variants" / "cheetah-malfunction-mole-x"
    var.mkdir(parents=True)
    rows = _rows("alternate500", {"mole": [105, 115, 125]}, {"mole": [1.0] * 4}, ALT, accuracy=0.7, comps=3)
    for r in rows:
        r["mixture"] = '{"score_window": 4}'
    write_results(pd.DataFrame(rows), var / "results.parquet")
    return var


def test_variant_table_sets_a_mole_setting_beside_the_main_methods(tmp_path):
    _main_and_variant(tmp_path)
    row = _claim(_lines(tmp_path), "cheetah-malfunction | alternate500 | `score_window=4`")
    assert "| 115 ± 10 | 0.70 | 3–3 |" in row
    assert "− mole: 5 [5, 5] (paired, n = 3)" in row and "− kshot: -25 [-25, -25]" in row


def test_status_flags_trials_measured_with_a_prior_that_is_no_longer_shipped(tmp_path):
    from mole_cli.io.checkpoint import file_digest
    from mole_cli.report.results import load, provenance

    _write(tmp_path, _rows("sign-negative", {"mole": [1, 2, 3]}))
    priors = tmp_path / "priors"
    (priors / "cheetah-malfunction").mkdir(parents=True)
    shipped = priors / "cheetah-malfunction" / "prior.safetensors"
    shipped.write_bytes(b"the prior shipped now")
    kept = tmp_path / "cheetah-malfunction" / "provenance.json"
    df = load(tmp_path, "cheetah-malfunction")
    for used, flagged in ((file_digest(shipped), False), ("0" * 64, True)):
        kept.write_text(json.dumps({"config": {"prior": "p/prior.safetensors"}, "prior_digest": used}))
        line = provenance(tmp_path, "cheetah-malfunction", df, priors=priors)
        assert ("measured with an earlier prior" in line) is flagged, line


def test_a_variant_measured_with_another_prior_is_not_compared_with_the_main_runs(tmp_path):
    var = _main_and_variant(tmp_path)
    (tmp_path / "cheetah-malfunction" / "provenance.json").write_text(json.dumps({"prior_digest": "a" * 64}))
    for digest, compared in (("a" * 64, True), ("b" * 64, False)):
        (var / "provenance.json").write_text(json.dumps({"prior_digest": digest}))
        row = _claim(_lines(tmp_path), "cheetah-malfunction | alternate500 | `score_window=4`")
        assert ("− mole: 5 [5, 5]" in row) is compared, row
        assert ("another prior than the main runs" in row) is not compared, row


def test_a_variant_that_adapts_gains_says_so_in_its_label(tmp_path):
    var = _main_and_variant(tmp_path)
    df = pd.read_parquet(var / "results.parquet").assign(adapt="gains", gain_lr=1.0)
    write_results(df, var / "results.parquet")
    row = _claim(_lines(tmp_path), "cheetah-malfunction | alternate500 | `adapt=gains, gain_lr=1; score_window=4`")
    assert "− mole: 5 [5, 5] (paired, n = 3)" in row


def test_a_variant_with_an_online_anchor_names_it_and_one_without_does_not(tmp_path):
    var = _main_and_variant(tmp_path)
    df = pd.read_parquet(var / "results.parquet")
    for anchor, label in ((0.0, "`score_window=4`"), (0.5, "`online_anchor=0.5; score_window=4`")):
        write_results(df.assign(online_anchor=anchor), var / "results.parquet")
        row = _claim(_lines(tmp_path), f"cheetah-malfunction | alternate500 | {label}")
        assert "− mole: 5 [5, 5] (paired, n = 3)" in row


def test_gains_section_judges_the_claims_on_its_own_trials_and_sets_each_method_beside_its_network_run(tmp_path):
    main = {"mole": [100, 110, 120], "kshot": [130, 140, 150], "continued": [90, 100, 110], "mbrl": [0, 0, 0],
            "mbrl-online": [0, 0, 0]}
    _write(tmp_path, _rows("alternate500", main, {m: [1.0] * 4 for m in main}, ALT))
    gains = {m: [r + (300 if m == "mole" else 10) for r in v] for m, v in main.items()}
    out = tmp_path / "gains" / "cheetah-malfunction"
    out.mkdir(parents=True)
    rows = _rows("alternate500", gains, {m: [1.0] * 4 for m in main}, ALT)
    for r in rows:
        r.update(adapt="gains", gain_lr=3.0, k=16, preset="full", precision="fp32",
                 mixture='{"detector": "cusum"}' if r["method"] == "mole" else "{}")
    write_results(pd.DataFrame(rows), out / "results.parquet")
    text = _lines(tmp_path)
    assert "## cheetah-malfunction, every method adapting actuator gains" in text
    assert "`--adapt gains --gain-lr 3 --k 16; MOLe's mixture detector=cusum`" in text
    # The main runs' MOLe is not first (kshot is); with gains it is, by 260 over kshot on every seed.
    assert "| **no** |" in _claim(text, "Malfunction, alternate500: MOLe best (")
    best = _claim(text, "Malfunction, adapting gains, alternate500: MOLe best (")
    assert "| yes |" in best and "MOLe − kshot = 260 [260, 260]" in best
    assert "| alternate500 | mole | 110 ± 10 (1.00) | 410 ± 10 (1.00) | 300 [300, 300] (paired, n = 3) |" in text
    assert "| alternate500 | kshot | 140 ± 10 (1.00) | 150 ± 10 (1.00) | 10 [10, 10] (paired, n = 3) |" in text
    assert "Malfunction, adapting gains, sign-negative" not in text  # not run with gains: no row


def test_no_gains_runs_no_gains_section(tmp_path):
    _write(tmp_path, _rows("alternate500", {"mole": [1, 2, 3]}, {"mole": [1.0] * 4}, ALT))
    assert "adapting actuator gains" not in _lines(tmp_path)


def test_a_claim_whose_methods_did_not_run_says_so_instead_of_a_verdict(tmp_path):
    """Without k-shot or mbrl the k-shot claim is "not run" and the forgetting claim names no control."""
    runs = {"mole": [100, 110, 120], "continued": [90, 100, 110]}
    seg = {"mole": [200.0, -50.0, 150.0, -40.0], "continued": [200.0, -50.0, 100.0, -60.0]}
    _write(tmp_path, _rows("alternate500", runs, seg, ALT))
    text = _lines(tmp_path)
    assert _claim(text, "Malfunction, alternate500: kshot insufficient").endswith("| not run |  |")
    forgetting = _claim(text, "Malfunction, alternate500: continued deteriorates")
    assert "| yes |" in forgetting and "mbrl" not in forgetting


def _with_horizon(path, horizon):
    write_results(pd.read_parquet(path).assign(horizon=horizon), path)


def test_a_variant_planned_over_another_horizon_is_not_compared_with_the_main_runs(tmp_path):
    var = _main_and_variant(tmp_path)
    _with_horizon(tmp_path / "cheetah-malfunction" / "results.parquet", 5)
    for horizon, compared in ((5, True), (10, False)):
        _with_horizon(var / "results.parquet", horizon)
        text = _lines(tmp_path)
        row = _claim(text, "cheetah-malfunction | alternate500 | `score_window=4`")
        assert ("− mole: 5 [5, 5]" in row) is compared, row
        assert ("not compared: planned at horizon 10 against 5 in the main runs" in row) is not compared, row
    assert any(line.startswith("- cheetah-malfunction:") and "planner ?, horizon 5" in line for line in text.splitlines())


def test_a_variant_that_observed_heights_another_way_is_not_compared_with_the_main_runs(tmp_path):
    from mole_cli.report.claims import heights_of

    var = _main_and_variant(tmp_path)
    main = tmp_path / "cheetah-malfunction" / "results.parquet"
    assert heights_of(pd.read_parquet(main).drop(columns="heights", errors="ignore")) == {"world"}  # older files
    write_results(pd.read_parquet(main).assign(heights="ground"), main)
    for heights, compared in (("ground", True), ("world", False)):
        write_results(pd.read_parquet(var / "results.parquet").assign(heights=heights), var / "results.parquet")
        row = _claim(_lines(tmp_path), "cheetah-malfunction | alternate500 | `score_window=4`")
        assert ("− mole: 5 [5, 5]" in row) is compared, row
        assert ("not compared: observed heights from the world against the ground in the main runs" in row) is not compared, row


def test_gains_runs_planned_over_another_horizon_are_not_set_beside_the_network_runs(tmp_path):
    main = {"mole": [100, 110, 120], "mbrl": [0, 0, 0]}
    _write(tmp_path, _rows("alternate500", main, {m: [1.0] * 4 for m in main}, ALT))
    _with_horizon(tmp_path / "cheetah-malfunction" / "results.parquet", 5)
    out = tmp_path / "gains" / "cheetah-malfunction"
    out.mkdir(parents=True)
    rows = _rows("alternate500", main, {m: [1.0] * 4 for m in main}, ALT)
    for r in rows:
        r.update(adapt="gains", gain_lr=3.0, k=16, preset="full", precision="fp32", mixture="{}", horizon=10)
    write_results(pd.DataFrame(rows), out / "results.parquet")
    text = _lines(tmp_path)
    assert "| alternate500 | all | not compared: planned at horizon 10 against 5 in the main runs | | |" in text
    assert "| alternate500 | mole | 110 ± 10" not in text


def test_the_ablation_says_when_its_trials_ran_on_another_cpu_than_the_main_runs(tmp_path):
    main = {"mole": [100, 110, 120], "mbrl": [0, 0, 0]}
    _write(tmp_path, _rows("alternate500", main, {m: [1.0] * 4 for m in main}, ALT))
    paper = tmp_path / "ablation" / "cheetah-malfunction"
    paper.mkdir(parents=True)
    write_results(pd.DataFrame(_rows("alternate500", main, {m: [1.0] * 4 for m in main}, ALT)),
                  paper / "results.parquet")
    for cpu, told in (("CPU A", False), ("CPU B", True)):
        (paper / "provenance.json").write_text(json.dumps({"cpu": cpu}))
        (tmp_path / "cheetah-malfunction" / "provenance.json").write_text(json.dumps({"cpu": "CPU A"}))
        text = _lines(tmp_path)
        assert "| cheetah-malfunction | alternate500 | mole |" in text
        assert ("- cheetah-malfunction: the paper-literal trials ran on CPU B, ours on CPU A" in text) is told


def test_paired_rows_pair_each_method_both_settings_ran_by_seed():
    from mole_cli.report.claims import paired_rows

    base = pd.DataFrame(_rows("hill", {"mole": [100, 200, 300], "kshot": [10, 20, 30]}))
    other = pd.DataFrame(_rows("hill", {"mole": [110, 230, 290], "mbrl": [1, 2, 3]})
                         + _rows("steep", {"mole": [5, 6, 7]}))
    rows = paired_rows(base, other)
    # kshot only in base, mbrl only in other, steep only in other: one row, MOLe on hill.
    assert len(rows) == 1 and rows[0] == "| hill | mole | 200 ± 100 (1.00) | 210 ± 92 (1.00) | 10 [-10, 30] (paired, n = 3) |"

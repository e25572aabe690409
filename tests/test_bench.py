"""`mole bench` (a tiny preset, few repeats: this checks what is measured, not how fast) and --device."""

import json

import pytest
import torch

from mole_cli.cli import main
from mole_cli.errors import MoleError
from mole_cli.io.checkpoint import load_model
from mole_cli.runtime import check_device
from mole_cli.stages import bench
from mole_cli.stages.bench_bf16 import EMULATED_AGREEMENT_STEPS, EMULATED_REPEATS
from mole_cli.stages.models import shipped_model
from mole_cli.stages.timing import time_interleaved_groups

EXPECTED = ["matmul fp32", "matmul bf16", "plan fp32", "plan bf16", "plan cem fp32", "plan cem bf16",
            "plan mppi fp32", "plan mppi bf16", "E+M 1 component", "E+M 5 components",
            "E+M 5 components vmap", "E+M 5 components all updated", "MAML meta-step loop", "MAML meta-step vmap", "MAML meta-step low-rank",
            "simulate", "MOLe step fp32", "MOLe step bf16"]


@pytest.fixture(scope="module")
def report():
    return bench.run_bench("test", repeats=2, agreement_steps=5)


def test_every_row_is_measured_with_its_work(report):
    names = [r.name for r in report.rows]
    for name in EXPECTED:
        assert name in names
    for r in report.rows:
        assert len(r.times_ms) >= 2 and all(t > 0 for t in r.times_ms)
        assert min(r.times_ms) <= r.median_ms <= max(r.times_ms)
    plan = report.row("plan fp32")
    # Work of one plan: horizon x an MLP forward over every candidate (test preset: 64 x 5, 2 x 32; 18 of the 21 obs columns are inputs).
    assert plan.gflop == pytest.approx(5 * bench.mlp_flop(64, [18 + 6, 32, 32, 21]) / 1e9)
    assert 0 < report.fraction(plan) and report.row("matmul fp32").gflops > 0
    # CEM and MPPI at their defaults spend iterations x candidates x horizon model evaluations.
    assert report.row("plan cem fp32").gflop == pytest.approx(5 * 5 * bench.mlp_flop(200, [18 + 6, 32, 32, 21]) / 1e9)
    assert report.row("plan mppi bf16").gflop == pytest.approx(2 * 5 * bench.mlp_flop(500, [18 + 6, 32, 32, 21]) / 1e9)
    assert 0.0 <= report.facts["bf16_same_first_action"] <= 1.0


def test_ratios_and_json(report, tmp_path):
    ratios = bench.ratios(report)
    assert set(ratios) >= {"plan fp32 / matmul fp32 throughput", "plan bf16 time / plan fp32 time",
                           "bf16 same first action", "E+M 5 / 1 components", "MAML loop / vmap",
                           "MOLe step bf16 median ms"}
    path = bench.write_json(report, tmp_path / "bench.json")
    body = json.loads(path.read_text())
    assert [r["name"] for r in body["rows"]] == [r.name for r in report.rows]
    row = next(r for r in body["rows"] if r["name"] == "plan fp32")
    assert row["min_ms"] <= row["median_ms"] <= row["max_ms"] and row["fraction_of_matmul"] > 0


def test_flop_count_of_an_mlp():
    assert bench.mlp_flop(10, [3, 4, 2]) == 2 * 10 * (3 * 4 + 4 * 2)


def test_bench_command_with_a_trained_model(tmp_path, capsys):
    out = tmp_path / "b.json"
    with pytest.raises(SystemExit) as info:
        main(["bench", "--preset", "test", "--repeats", "2", "--json", str(out),
              "--model", str(shipped_model("cheetah", "malfunction", "mbrl"))])
    assert info.value.code == 0
    body = json.loads(out.read_text())
    _, model, _ = load_model(shipped_model("cheetah", "malfunction", "mbrl"))
    assert body["facts"]["hidden"] == list(model.config.hidden_sizes) != [32, 32]  # the model's, not the preset's
    assert "plan bf16" in capsys.readouterr().out


@pytest.mark.parametrize("device, fragment", [("gpu", "valid choices"), ("cuda:x", "valid choices")])
def test_bad_device_names_are_one_line_errors(device, fragment):
    with pytest.raises(MoleError, match=fragment):
        check_device(device)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("argv", [
    ["trial", "--env", "point", "--schedule", "aba"],
    ["meta-train", "--env", "point", "--family", "switch", "--preset", "test"],
    ["collect", "--env", "point", "--family", "switch"],
    ["compare", "--env", "point", "--schedules", "aba"],
])
def test_cuda_without_a_gpu_is_one_line_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as info:
        main(argv + ["--device", "cuda"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "no CUDA GPU" in err and len(err.strip().splitlines()) == 1


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_meta_train_and_trial_run_on_cuda(tmp_path):
    from mole_cli.config import meta_train_config, trial_config
    from mole_cli.stages.metatrain import meta_train
    from mole_cli.stages.trial import run_trial

    out = tmp_path / "mt"
    meta_train(meta_train_config("point", "switch", "test", iterations=1, epochs=2, steps_per_iteration=64,
                                 tasks_per_iteration=2, device="cuda"), out)
    for method in ("mole", "mbrl-online"):
        tc = trial_config(env="point", family="switch", schedule="aba", method=method, seed=0, preset="test",
                          steps=30, prior=str(out / "prior.safetensors"), plain=str(out / "mbrl.safetensors"),
                          device="cuda")
        res = run_trial(tc, tmp_path / method, show_progress=False)
        assert res.summary["steps"] == 30


def test_sweep_rounds_mirror_the_worker_order(monkeypatch):
    # A host that drifts during the sweep must not favour one worker count: rounds run 1, 2, then
    # 2, 1, and each call's wall time lands under its own worker count.
    import mole_cli.stages.compare

    calls = []
    monkeypatch.setattr(mole_cli.stages.compare, "run_compare", lambda **kw: calls.append((kw["workers"], kw["out"].name)))
    times = bench.sweep_speedup(repeats=3)
    assert [w for w, _ in calls] == [1, 2, 2, 1, 1, 2]
    assert len({out for _, out in calls}) == 6  # every round writes its own directory
    assert sorted(times) == [1, 2] and all(len(t) == 3 and all(x >= 0 for x in t) for t in times.values())


def test_sweep_repeats_must_be_positive(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--sweep", "--sweep-repeats", "0"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sweep-repeats must be a positive integer" in err[0]


def test_emulated_bf16_rows_get_their_own_fewer_repeats():
    calls = {"fast": 0, "slow": 0}
    fns = [lambda: calls.__setitem__("fast", calls["fast"] + 1), lambda: calls.__setitem__("slow", calls["slow"] + 1)]
    times = time_interleaved_groups([fns[0], fns[1], fns[0]], [False, True, False], repeats=6, slow_repeats=2)
    assert [len(t) for t in times] == [6, 2, 6]
    assert calls == {"fast": 2 * (6 + 3), "slow": 2 + 3}  # each group after its own 3 warm-up rounds


def test_a_cpu_without_native_bf16_shortens_the_bf16_rows(monkeypatch):
    monkeypatch.setattr(bench, "native_bf16", lambda: None)
    rep = bench.run_bench("test", repeats=5, agreement_steps=50)
    rows = {r.name: r for r in rep.rows}
    assert len(rows["plan bf16"].times_ms) == EMULATED_REPEATS and len(rows["plan fp32"].times_ms) == 5
    assert len(rows["MOLe step bf16"].times_ms) == EMULATED_REPEATS
    assert rep.facts["bf16_native"] == "emulated" and rep.facts["bf16_agreement_steps"] == EMULATED_AGREEMENT_STEPS


def test_bench_keeps_an_existing_json_file_unless_forced_and_refuses_bad_targets(tmp_path, capsys):
    kept = tmp_path / "kept.json"
    kept.write_text("keep")
    for target, fragment in ((kept, "already exists; pass --force"), (tmp_path, "is a directory")):
        with pytest.raises(SystemExit) as info:
            main(["bench", "--preset", "test", "--repeats", "1", "--json", str(target)])
        assert info.value.code == 2 and fragment in capsys.readouterr().err
    assert kept.read_text() == "keep"
    crawler = shipped_model("crawler", "cripple", "prior")
    with pytest.raises(SystemExit) as info:
        main(["bench", "--breakdown", "--repeats", "1", "--model", str(crawler)])
    assert info.value.code == 2 and "crawler" in capsys.readouterr().err


@pytest.mark.parametrize("args, fragment", [
    (["--precision", "fp32"], "--precision does not apply without --breakdown"),
    (["--breakdown", "--sweep"], "--sweep does not apply with --breakdown"),
    (["--breakdown", "--sweep", "--sweep-repeats", "3"], "--sweep, --sweep-repeats do not apply with --breakdown"),
])
def test_options_of_the_other_mode_are_refused(args, fragment, capsys, tmp_path):
    out = tmp_path / "b.json"
    with pytest.raises(SystemExit) as info:
        main(["bench", "--preset", "test", "--repeats", "1", "--json", str(out), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert info.value.code == 2 and len(err) == 1 and fragment in err[0]
    assert not out.exists()

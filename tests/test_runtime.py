"""runtime and CLI settings: precision auto, and run-time settings recorded in each run's config."""


def test_precision_auto_follows_the_cpus_bf16_flags():
    from mole_cli.runtime import native_bf16, resolve_precision

    amx = "processor\t: 0\nflags\t\t: fpu sse2 avx512f amx_bf16 amx_tile\n"
    zen4 = "flags\t\t: fpu avx2 avx512f avx512_bf16\n"
    old = "flags\t\t: fpu sse2 avx2 fma\n"
    assert native_bf16("cpu", amx) == "amx_bf16" and native_bf16("cpu", zen4) == "avx512_bf16"
    assert native_bf16("cpu", old) is None
    assert resolve_precision("auto", "cpu", amx) == "bf16" and resolve_precision("auto", "cpu", old) == "fp32"
    assert resolve_precision("fp32", "cpu", amx) == "fp32" and resolve_precision("bf16", "cpu", old) == "bf16"


def test_trial_records_what_precision_auto_chose(tmp_path):
    import json

    from typer.testing import CliRunner

    from mole_cli.cli import app
    from mole_cli.runtime import resolve_precision

    out = tmp_path / "t"
    result = CliRunner().invoke(app, ["trial", "--env", "cheetah", "--schedule", "sign-negative", "--method", "kshot",
                                      "--preset", "test", "--steps", "3", "--precision", "auto", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads((out / "config.json").read_text())["precision"] == resolve_precision("auto")


def test_compare_passes_lr_and_k_to_every_trial(tmp_path):
    import json

    from typer.testing import CliRunner

    from mole_cli.cli import app

    out = tmp_path / "c"
    result = CliRunner().invoke(app, ["compare", "--env", "cheetah", "--schedules", "sign-negative", "--methods",
                                      "kshot", "--seeds", "1", "--steps", "2", "--preset", "test", "--lr", "0.01",
                                      "--k", "16", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    (cfg,) = [json.loads(p.read_text()) for p in out.glob("trials/*/config.json")]
    assert (cfg["lr"], cfg["k"]) == (0.01, 16) and "lr" not in cfg["settings_from_model"]

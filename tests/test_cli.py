"""The CLI edge: subcommands listed, one-line errors with exit code 2, arguments reach stages."""

import subprocess
import sys

import pytest

from mole_cli.cli import main


def run_main(args, capsys):
    with pytest.raises(SystemExit) as info:
        main(args)
    out, err = capsys.readouterr()
    return info.value.code, out, err


def test_help_lists_the_six_subcommands(capsys):
    code, out, _ = run_main(["--help"], capsys)
    assert code in (0, None)
    for cmd in ("collect", "meta-train", "trial", "compare", "plot", "info"):
        assert cmd in out


@pytest.mark.parametrize("cmd", ["collect", "meta-train", "trial", "compare", "plot", "info"])
def test_every_subcommand_has_real_help(cmd, capsys):
    code, out, _ = run_main([cmd, "--help"], capsys)
    assert code in (0, None)
    assert "Usage" in out and len(out.splitlines()) > 5


def test_unknown_env_is_one_line_exit_2_listing_envs(capsys):
    code, out, err = run_main(["trial", "--env", "nosuch", "--schedule", "normal"], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert "nosuch" in lines[0] and "cheetah" in lines[0] and "crawler" in lines[0] and "point" in lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize("method, options, fragment", [
    ("kshot", {"--mixture": "em_iters=2"}, "--mixture does not apply to method kshot (its online options: --lr, "
     "--online-steps, --max-grad-norm, --adapt, --gain-lr); drop it"),
    ("mbrl", {"--lr": "0.1", "--adapt": "gains"}, "--lr, --adapt do not apply to method mbrl (it never adapts); drop them"),
    ("mole", {"--online-steps": "3"}, "--online-steps does not apply to method mole"),
    ("kshot", {"--online-optimizer": "adam"}, "--online-optimizer does not apply to method kshot"),
])
def test_a_trial_refuses_options_its_method_never_reads(method, options, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    flags = [x for pair in options.items() for x in pair]
    code, _, err = run_main(["trial", "--env", "point", "--schedule", "normal", "--method", method, *flags], capsys)
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["trial", "--env", "point", "--schedule", "zzz"], "valid choices"),
        (["trial", "--env", "point", "--schedule", "normal", "--method", "zzz"], "valid choices"),
        (["trial", "--env", "point", "--schedule", "normal:10,bad"], "expected name:length"),
        (["trial", "--env", "point", "--schedule", "normal", "--steps", "0"], "positive"),
        (["trial", "--env", "point", "--schedule", "normal", "--seed", "-1"], "non-negative"),
        (["trial", "--env", "point", "--schedule", "normal", "--seed", str(2**63)], "at most 9,223,372,036,854,775,807"),
        (["meta-train", "--env", "point", "--family", "switch", "--seed", str(2**64)], "2**63 - 1"),
        (["meta-train", "--env", "point", "--family", "zzz"], "valid choices"),
        (["meta-train", "--env", "point", "--family", "switch", "--preset", "zzz"], "valid choices"),
        (["collect", "--env", "point", "--family", "switch", "--policy", "zzz"], "valid choices"),
        (["trial", "--env", "point"], "missing option --schedule"),
        (["collect", "--env", "point"], "Missing option"),
        (["plot", "posteriors", "nosuch.mcap"], "nosuch.mcap"),
        (["plot", "training", "nosuch.parquet"], "nosuch.parquet"),
        (["info", "nosuch.mcap"], "nosuch.mcap"),
        (["trial", "--env", "point", "--schedule", "normal", "--mixture", "zz=1"], "key one of"),
        (["trial", "--env", "point", "--schedule", "normal", "--mixture", "em_iters=0"], ">= 1"),
        (["trial", "--env", "point", "--schedule", "normal", "--precision", "fp8"], "valid choices"),
        (["trial", "--env", "point", "--schedule", "normal", "--steps", "99999999999999999999"], "at most 1,000,000"),
        (["trial", "--env", "point", "--schedule", "normal:99999999999999999999"], "at most 1,000,000"),
        (["compare", "--env", "point", "--schedules", "normal", "--steps", "2000000"], "at most 1,000,000"),
        (["trial", "--env", "point", "--schedule", "normal", "--planner", "ilqr"], "valid choices: cem, gait, mppi, rs"),
        (["trial", "--env", "cheetah", "--schedule", "normal", "--planner", "gait"], "valid planners for it: rs, cem, mppi"),
        (["compare", "--env", "cheetah", "--schedules", "normal", "--planner", "gait"], "needs a task with a gait family"),
        (["meta-train", "--env", "point", "--family", "switch", "--planner", "gait"], "needs a task with a gait family"),
        (["trial", "--env", "point", "--schedule", "normal", "--planner", "cem", "--horizon", "0"], "positive"),
        (["trial", "--env", "point", "--schedule", "normal", "--candidates", "-3"], "positive"),
        (["trial", "--env", "point", "--schedule", "normal", "--candidates", "1000000000"], "--candidates must be at most 100,000"),
        (["compare", "--env", "point", "--schedules", "normal", "--horizon", "5000"], "--horizon must be at most 1,000"),
        (["meta-train", "--env", "point", "--family", "switch", "--candidates", "100001"], "at most 100,000"),
        (["trial", "--env", "point", "--schedule", "normal", "--k", "2000000"], "--k must be at most 1,000,000"),
        (["meta-train", "--env", "point", "--family", "switch", "--k", "2000000"], "--k must be at most"),
        (["meta-train", "--env", "point", "--family", "switch", "--planner", "x"], "valid choices"),
        (["meta-train", "--env", "point", "--family", "switch", "--random-steps", "0"], "positive"),
        (["meta-train", "--env", "point", "--family", "switch", "--inner-max-grad-norm", "0"], "--inner-max-grad-norm must be a finite number > 0"),
        (["collect", "--env", "point", "--family", "switch", "--candidates", "0"], "positive"),
        (["collect", "--env", "point", "--family", "switch", "--rollouts", "100000", "--steps", "1000"],
         "is 100,000,000 transitions; one collection holds at most 10,000,000"),
        (["trial", "--env", "point", "--schedule", "normal", "--max-grad-norm", "-1"], "--max-grad-norm must be a finite number >= 0"),
        (["compare", "--env", "point", "--schedules", "normal", "--max-grad-norm", "nan"], "--max-grad-norm must be"),
        (["trial", "--env", "point", "--schedule", "normal", "--mixture", "max_grad_norm=-1"], "max_grad_norm must be"),
        (["trial", "--env", "point", "--schedule", "normal", "--online-optimizer", "rmsprop"], "valid choices: sgd, adam"),
        (["compare", "--env", "point", "--schedules", "normal", "--online-optimizer", "adam:0"], "must be a finite number > 0"),
        (["trial", "--env", "point", "--schedule", "normal", "--mixture", "optimizer=lbfgs"], "valid choices: sgd, adam"),
        (["trial", "--env", "point", "--schedule", "normal", "--online-anchor", "1.5"], "--online-anchor must be a number in [0, 1]"),
        (["compare", "--env", "point", "--schedules", "normal", "--online-anchor", "-0.1"], "--online-anchor must be"),
        (["trial", "--env", "point", "--schedule", "normal", "--mixture", "anchor=nan"], "mixture anchor must be"),
    ],
)
def test_bad_inputs_are_one_line_errors(args, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written: the default output folders are relative
    code, out, err = run_main(args, capsys)
    assert not list(tmp_path.iterdir()), list(tmp_path.iterdir())
    assert code == 2
    assert fragment in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_a_directory_given_as_a_model_file_is_named_as_one(capsys, tmp_path):
    code, _, err = run_main(["trial", "--env", "point", "--schedule", "normal", "--prior", str(tmp_path),
                             "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "is a directory" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_installed_entry_point_exit_code():
    proc = subprocess.run([sys.executable, "-m", "mole_cli.cli", "trial", "--env", "nosuch", "--schedule", "x"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1


def test_trial_help_names_every_mixture_setting():
    import dataclasses

    import typer

    from mole_cli.cli import app
    from mole_cli.online.mixture_config import MixtureConfig

    trial = typer.main.get_command(app).commands["trial"]
    help_text = next(p.help for p in trial.params if p.name == "mixture")
    keys = help_text.split("Keys:")[1].rstrip(".").replace(" ", "").split(",")
    assert keys == [f.name for f in dataclasses.fields(MixtureConfig) if f.name != "vectorize"]
    from mole_cli.online.mixture_config import NAMED_MIXTURES

    assert all(f"{name}:" in help_text.split("Keys:")[0] for name in NAMED_MIXTURES)

"""`mole info DIR`: a trial, a meta-train run and a compare sweep described, whole and interrupted."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mole_cli.cli import main
from mole_cli.config import meta_train_config, trial_config
from mole_cli.errors import MoleError
from mole_cli.io.inspect_run import describe_run
from mole_cli.stages.compare import run_compare
from mole_cli.stages.metatrain import meta_train
from mole_cli.stages.trial import run_trial

QUICK = dict(iterations=2, epochs=2, steps_per_iteration=64, tasks_per_iteration=2)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    models = root / "meta"
    meta_train(meta_train_config("point", "switch", "test", **QUICK), models)
    prior, plain = models / "prior.safetensors", models / "mbrl.safetensors"
    trial = root / "trial"
    run_trial(trial_config(env="point", family="switch", schedule="aba", method="kshot", seed=3, preset="test",
                           steps=20, prior=str(prior), plain=str(plain)), trial, show_progress=False)
    sweep = root / "sweep"
    run_compare(env="point", schedules="aba", methods="mbrl,kshot", seeds=1, steps=10, workers=1, threads=1,
                out=sweep, preset="test", prior=prior, plain=plain, echo=False)
    return {"meta-train": models, "trial": trial, "compare": sweep}


def test_whole_runs_of_each_kind(runs):
    trial = describe_run(runs["trial"])
    assert trial.ok and trial.kind == "trial run"
    assert (trial.get("method"), trial.get("seed"), trial.get("steps")) == ("kshot", "3", "20")
    summary = json.loads((runs["trial"] / "summary.json").read_text())
    assert trial.get("return") == f"{summary['return']:.1f}"
    assert trial.get("run.mcap").startswith("whole") and trial.get("steps.parquet").startswith("whole")
    meta = describe_run(runs["meta-train"])
    assert meta.ok and meta.get("iterations") == "2 of 2" and meta.get("prior.safetensors").startswith("whole")
    state = json.loads((runs["meta-train"] / "state.json").read_text())
    assert meta.get("selected prior") == f"iteration {state['selected_iteration']}"
    sweep = describe_run(runs["compare"])
    assert sweep.ok and sweep.get("trials finished") == "2 of 2"


def test_interrupted_and_damaged_runs_are_not_whole(runs, tmp_path):
    trial = shutil.copytree(runs["trial"], tmp_path / "trial")
    mcap = trial / "run.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    d = describe_run(trial)
    assert not d.ok and d.get("run.mcap").startswith("NOT WHOLE")
    (trial / "summary.json").unlink()
    assert "unfinished: no summary.json" in describe_run(trial).get("problem")
    meta = shutil.copytree(runs["meta-train"], tmp_path / "meta")
    state = json.loads((meta / "state.json").read_text())
    (meta / "state.json").write_text(json.dumps({**state, "completed_iterations": 1}))
    assert describe_run(meta).get("problem") == ("unfinished: 1 of 2 iterations (the same `mole meta-train` "
                                                 "command resumes it)")
    (meta / "state.json").write_text('{"config": [1], "completed_iterations": "two"}')  # damaged, not a crash
    assert describe_run(meta).get("problem").startswith("unfinished: two of None")
    (trial / "summary.json").write_text('{"return": null, "wall_s": "x"}')
    assert describe_run(trial).get("return") == "None"
    sweep = shutil.copytree(runs["compare"], tmp_path / "sweep")
    first = next(p for p in sorted((sweep / "trials").iterdir()) if p.is_dir())
    first.joinpath("summary.json").unlink()
    d = describe_run(sweep)
    assert not d.ok and d.get("trials finished") == "1 of 2"
    shutil.rmtree(first)  # killed before that trial started: the sweep's arguments still count it
    d = describe_run(sweep)
    assert not d.ok and d.get("trials finished") == "1 of 2"


def test_info_on_folders_exit_codes(runs, tmp_path, capsys):
    def info(path: Path) -> tuple[int, str, str]:
        with pytest.raises(SystemExit) as exc:
            main(["info", str(path), "--json"])
        out = capsys.readouterr()
        return exc.value.code, out.out, out.err

    code, out, _ = info(runs["meta-train"])
    assert code == 0 and json.loads(out)["kind"] == "meta-train run" and json.loads(out)["whole"]
    code, out, _ = info(runs["trial"] / "summary.json")  # a run's JSON file: its run
    assert code == 0 and json.loads(out)["kind"] == "trial run"
    (tmp_path / "notes.txt").write_text("keep")
    code, _, err = info(tmp_path)
    assert code == 2 and err.count("\n") == 1 and "not a mole run folder" in err
    with pytest.raises(MoleError):
        describe_run(tmp_path / "nowhere")

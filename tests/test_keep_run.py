"""scripts/keep-run.sh: a run kept outside runs/ resumes to the same models as an uninterrupted one."""

import shutil
import subprocess
from pathlib import Path

import torch

from mole_cli.config import meta_train_config
from mole_cli.io.checkpoint import load_model
from mole_cli.stages.metatrain import meta_train

ROOT = Path(__file__).resolve().parents[1]
QUICK = dict(epochs=2, steps_per_iteration=96, tasks_per_iteration=3)


def test_kept_run_resumes_bit_for_bit(tmp_path):
    whole = tmp_path / "whole"
    meta_train(meta_train_config("point", "switch", "test", iterations=3, **QUICK), whole)
    part = tmp_path / "part"
    meta_train(meta_train_config("point", "switch", "test", iterations=2, **QUICK), part)
    kept = tmp_path / "kept"
    done = subprocess.run(["bash", str(ROOT / "scripts" / "keep-run.sh"), str(part), str(kept)], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (kept / "checkpoints" / "iter01-mbrl.safetensors").exists()  # the last iteration's models are kept
    assert not (kept / "checkpoints" / "iter00-mbrl.safetensors").exists()  # older plain models are not needed
    resumed = tmp_path / "resumed"
    shutil.copytree(kept, resumed)
    meta_train(meta_train_config("point", "switch", "test", iterations=3, **QUICK), resumed)
    for kind in ("prior", "mbrl"):
        a, _, _ = load_model(whole / f"{kind}.safetensors")
        b, _, _ = load_model(resumed / f"{kind}.safetensors")
        assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_run_without_a_finished_iteration_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    done = subprocess.run(["bash", str(ROOT / "scripts" / "keep-run.sh"), str(tmp_path / "empty"), str(tmp_path / "k")],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and "no state.json" in done.stderr and not (tmp_path / "k").exists()

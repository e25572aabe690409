"""mole_cli.report.training_md: TRAINING.md states the command and each iteration's held-out losses."""

import json

import pandas as pd

from mole_cli.report import training_md


def test_table_rows_come_from_the_end_of_iteration_evaluations(tmp_path):
    rows = []
    for it, (pre, post, plain) in enumerate([(0.30, 0.20, 0.25), (0.20, 0.10, 0.20)]):
        rows.append(dict(iteration=it, epoch=0, model="prior", train_loss=1.0, val_pre=9.0, val_post=9.0,
                         data_size=100 * (it + 1), seconds=5.0))
        rows.append(dict(iteration=it, epoch=-1, model="prior", train_loss=float("nan"), val_pre=pre,
                         val_post=post, data_size=100 * (it + 1), seconds=60.0 * (it + 1)))
        rows.append(dict(iteration=it, epoch=-1, model="mbrl", train_loss=float("nan"), val_pre=plain + 0.01,
                         val_post=plain, data_size=100 * (it + 1), seconds=60.0 * (it + 1)))
    pd.DataFrame(rows).to_parquet(tmp_path / "training_log.parquet")
    cfg = {"env": "point", "family": "switch", "preset": "paper", "iterations": 2}
    (tmp_path / "state.json").write_text(json.dumps({"command": "mole meta-train --env point", "completed_iterations": 2,
                                                     "config": cfg}))
    text = training_md.main(tmp_path)
    assert text.startswith("# point-switch (paper preset)") and "mole meta-train --env point" in text
    assert "| 0 | 100 | 0.2600 -> 0.2500 | 0.3000 -> 0.2000 | 0.800 | 60 |" in text
    assert "| 1 | 200 | 0.2100 -> 0.2000 | 0.2000 -> 0.1000 | 0.500 | 120 |" in text
    assert "summed iteration time 3 min" in text


def test_run_notes_of_the_earlier_file_are_carried_over(tmp_path):
    rows = [dict(iteration=0, epoch=-1, model=m, train_loss=float("nan"), val_pre=0.3, val_post=0.2,
                 data_size=100, seconds=60.0) for m in ("prior", "mbrl")]
    pd.DataFrame(rows).to_parquet(tmp_path / "training_log.parquet")
    cfg = {"env": "point", "family": "switch", "preset": "paper", "iterations": 1}
    (tmp_path / "state.json").write_text(json.dumps({"command": "mole meta-train", "completed_iterations": 1,
                                                     "config": cfg}))
    old = tmp_path / "OLD.md"
    old.write_text("# old table\n\n| stale |\n\n## Run notes (hand-written)\n\nRan on a quiet CPU.\n")
    text = training_md.main(tmp_path, old)
    assert text.endswith("## Run notes (hand-written)\n\nRan on a quiet CPU.\n")
    assert "stale" not in text and text.count("## Run notes") == 1
    assert "## Run notes" not in training_md.main(tmp_path, tmp_path / "missing.md")
    old.write_text("# no notes here\n")
    assert "## Run notes" not in training_md.main(tmp_path, old)

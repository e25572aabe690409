"""TRAINING.md of a finished meta-train run: the exact command, the resolved config and, per
iteration, the held-out validation losses (the `epoch == -1` rows of training_log.parquet).

Usage: python scripts/training_md.py RUN_DIR > TRAINING.md
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd


def table(log: pd.DataFrame) -> list[str]:
    rows = ["| iteration | transitions | plain: before -> after | prior: before -> after | "
            "prior adapted / plain adapted | seconds |", "|---|---|---|---|---|---|"]
    ev = log[log["epoch"] == -1]
    for it, sub in ev.groupby("iteration"):
        p = sub[sub["model"] == "prior"].iloc[0]
        m = sub[sub["model"] == "mbrl"].iloc[0]
        rows.append(f"| {it} | {int(p['data_size']):,} | {m['val_pre']:.4f} -> {m['val_post']:.4f} | "
                    f"{p['val_pre']:.4f} -> {p['val_post']:.4f} | {p['val_post'] / m['val_post']:.3f} | "
                    f"{float(sub['seconds'].max()):.0f} |")
    return rows


def main(run: Path) -> str:
    state = json.loads((run / "state.json").read_text())
    cfg = state["config"]
    log = pd.read_parquet(run / "training_log.parquet")
    secs = log[log["epoch"] == -1].groupby("iteration")["seconds"].max()
    lines = [f"# {cfg['env']}-{cfg['family']} ({cfg['preset']} preset)", "", "Made by:", "", "```",
             state["command"], "```", "",
             f"Finished iterations: {state['completed_iterations']}; summed iteration time "
             f"{secs.sum() / 60:.0f} min (wall seconds the log records per iteration).", "",
             "Held-out validation windows of each iteration (K = M = 16, one adapt step of the inner lr):", "",
             *table(log), "", "Resolved config:", "", "```json", json.dumps(cfg, indent=2, sort_keys=True), "```", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(Path(sys.argv[1])), end="")

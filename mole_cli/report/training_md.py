"""TRAINING.md of a finished meta-train run: the exact command, the resolved config and, per
iteration, the held-out validation losses (the `epoch == -1` rows of training_log.parquet).

Usage: python -m mole_cli.report.training_md RUN_DIR [OLD_TRAINING_MD] > TRAINING.md

With OLD_TRAINING_MD (the shipped file of the same run), its hand-written "## Run notes" section
is carried over, so reshipping a run does not lose what was written about it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from mole_cli.report.training_report import evaluations


def table(log: pd.DataFrame) -> list[str]:
    rows = ["| iteration | transitions | plain: before -> after | prior: before -> after | "
            "prior adapted / plain adapted | seconds |", "|---|---|---|---|---|---|"]
    for r in evaluations(log):
        rows.append(f"| {r['iteration']} | {r['data']:,} | {r['plain_pre']:.4f} -> {r['plain_post']:.4f} | "
                    f"{r['prior_pre']:.4f} -> {r['prior_post']:.4f} | {r['prior_post'] / r['plain_post']:.3f} | "
                    f"{r['seconds']:.0f} |")
    return rows


def selection(log: pd.DataFrame, state: dict) -> list[str]:
    """Which iteration's prior ships, and every checkpoint's score behind the choice."""
    if "selected_iteration" not in state:
        return []
    rows = log[log["epoch"] == -2].sort_values("iteration")
    scores = ", ".join(f"{int(r.iteration)}: {r.val_post:.4f}" for r in rows.itertuples())
    return [f"Shipped prior: iteration {state['selected_iteration']}, the lowest held-out loss one adapt step "
            f"after, each checkpoint scored on the last iteration's validation windows ({scores})."]


NOTES = "## Run notes"


def run_notes(old: Path | None) -> list[str]:
    """The hand-written notes section of an earlier TRAINING.md, if there is one (to the end of the file)."""
    if old is None or not old.exists():
        return []
    text = old.read_text()
    at = text.find(NOTES)
    return text[at:].rstrip("\n").split("\n") + [""] if at >= 0 else []


def main(run: Path, notes_from: Path | None = None) -> str:
    state = json.loads((run / "state.json").read_text())
    cfg = state["config"]
    log = pd.read_parquet(run / "training_log.parquet")
    total = sum(r["seconds"] for r in evaluations(log))
    lines = [f"# {cfg['env']}-{cfg['family']} ({cfg['preset']} preset)", "", "Made by:", "", "```",
             state["command"], "```", "",
             f"Finished iterations: {state['completed_iterations']} of {cfg['iterations']}; summed iteration time "
             f"{total / 60:.0f} min (wall seconds the log records per iteration).", "",
             *selection(log, state), "",
             f"Held-out validation windows of each iteration (K = {cfg.get('k', 16)}, M = {cfg.get('m', 16)}; prior: one adapt step of "
             "its inner lr, plain: of the online step it uses):", "",
             *table(log), "", "Resolved config:", "", "```json", json.dumps(cfg, indent=2, sort_keys=True), "```", "",
             *run_notes(notes_from)]
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else None), end="")

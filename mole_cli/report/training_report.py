"""Validation figures of meta-train runs, from their training logs.

For each run: per iteration, the end-of-iteration evaluation on held-out rollouts of unseen
training-distribution tasks: loss of the unadapted prior, after one adapt step from the prior,
and after one adapt step from the plain model; and the iteration's wall time.
Usage: python -m mole_cli.report.training_report RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd


def evaluations(log: pd.DataFrame) -> list[dict]:
    """One dict per iteration from the log's end-of-iteration (``epoch == -1``) rows."""
    out = []
    for it, rows in log[log["epoch"] == -1].groupby("iteration"):
        p = rows[rows["model"] == "prior"].iloc[0]
        m = rows[rows["model"] == "mbrl"].iloc[0]
        out.append(dict(iteration=int(it), data=int(p["data_size"]), prior_pre=float(p["val_pre"]),
                        prior_post=float(p["val_post"]), plain_pre=float(m["val_pre"]),
                        plain_post=float(m["val_post"]), seconds=float(rows["seconds"].max())))
    return out


def main(runs: list[Path]) -> None:
    print("| run | iteration | data | prior (unadapted) | prior adapted | ratio | plain adapted | prior adapted / plain adapted | iteration s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for run in runs:
        rows = evaluations(pd.read_parquet(run / "training_log.parquet"))
        for r in rows:
            print(f"| {run.name} | {r['iteration']} | {r['data']} | {r['prior_pre']:.4f} | {r['prior_post']:.4f} | "
                  f"{r['prior_post'] / r['prior_pre']:.3f} | {r['plain_post']:.4f} | "
                  f"{r['prior_post'] / r['plain_post']:.3f} | {r['seconds']:.0f} |")
        print(f"| {run.name} | total | | | | | | | {sum(r['seconds'] for r in rows):.0f} |")


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])

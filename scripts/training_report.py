"""Validation figures of meta-train runs (the issue-3 yardstick), from their training logs.

For each run: per iteration, the end-of-iteration evaluation on held-out rollouts of unseen
training-distribution tasks: loss of the unadapted prior, after one adapt step from the prior,
and after one adapt step from the plain model; and the iteration's wall time.
Usage: python scripts/training_report.py RUN_DIR [RUN_DIR ...]
"""

import sys
from pathlib import Path

import pyarrow.parquet as pq


def main(runs: list[Path]) -> None:
    print("| run | iteration | data | prior (unadapted) | prior adapted | ratio | plain adapted | prior adapted / plain adapted | iteration s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for run in runs:
        log = pq.read_table(run / "training_log.parquet").to_pandas()
        ev = log[log["epoch"] == -1]
        total = 0.0
        for it, rows in ev.groupby("iteration"):
            p = rows[rows["model"] == "prior"].iloc[0]
            m = rows[rows["model"] == "mbrl"].iloc[0]
            secs = float(rows["seconds"].max())
            total += secs
            print(f"| {run.name} | {it} | {int(p['data_size'])} | {p['val_pre']:.4f} | {p['val_post']:.4f} | "
                  f"{p['val_post'] / p['val_pre']:.3f} | {m['val_post']:.4f} | {p['val_post'] / m['val_post']:.3f} | {secs:.0f} |")
        print(f"| {run.name} | total | | | | | | | {total:.0f} |")


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])

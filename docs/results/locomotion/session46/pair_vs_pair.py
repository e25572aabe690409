"""Terrain trials of two model pairs, both observing heights above the ground, same seeds, CPU
kind, horizon and precision: a prior meta-trained from the plain model's weights at the paper's
inner step (``--prior-init plain --inner-lr 0.01``) against the shipped pair.

Usage: PYTHONPATH=. python docs/results/locomotion/session46/pair_vs_pair.py NEW SHIPPED

NEW and SHIPPED are the two compares' results.parquet. Prints, per schedule and method, each
pair's return (upright share) and new − shipped paired over seeds; then the return of the flat
start (segment 0, the 10 m before the first piece) and how far the trials got.
"""

import sys

import numpy as np
import pandas as pd

from mole_cli.report.claims import paired_rows
from mole_cli.report.intervals import difference

PIECE_END = {"basin": 16.0, "hill": 16.0, "steep": 28.0, "landscape": 37.0}

new, shipped = (pd.read_parquet(p) for p in sys.argv[1:3])
shipped = shipped[shipped["seed"].isin(set(new["seed"]))]
print("| schedule | method | shipped pair: return (upright) | new pair: return (upright) | new − shipped (95%, paired) |")
print("|---|---|---|---|---|")
print("\n".join(paired_rows(shipped, new)))


def flat_start(df: pd.DataFrame, schedule: str, method: str) -> dict[int, float]:
    rows = df[(df["schedule"] == schedule) & (df["method"] == method)]
    return {int(r.seed): float(np.asarray(r.segment_returns)[0]) for r in rows.itertuples()}


print("\n| schedule | method | flat start: shipped | new | new − shipped | final x (m), mean / max, past the first piece: shipped | new |")
print("|---|---|---|---|---|---|---|")
for (schedule, method), g in new.groupby(["schedule", "method"], sort=False):
    s = shipped[(shipped["schedule"] == schedule) & (shipped["method"] == method)]
    a, b = flat_start(s, schedule, method), flat_start(g, schedule, method)
    end = PIECE_END[schedule]
    cells = [f"{d['final_x'].mean():.1f} / {d['final_x'].max():.1f}, {int((d['final_x'] > end).sum())} of {len(d)}"
             for d in (s, g)]
    print(f"| {schedule} | {method} | {np.mean(list(a.values())):.0f} | {np.mean(list(b.values())):.0f} | "
          f"{difference(b, a).text()} | {cells[0]} | {cells[1]} |")

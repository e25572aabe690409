"""Markdown rows of a `mole compare` results.parquet: per method, return per seed, mean ± std,
segment means, final x, upright, components and MOLe's matching accuracy.

    python docs/results/gains/summarise.py RESULTS.parquet [RESULTS.parquet ...]
"""

import json
import sys

import numpy as np
import pandas as pd

df = pd.concat([pd.read_parquet(p) for p in sys.argv[1:]], ignore_index=True)
for (schedule, method), g in df.groupby(["schedule", "method"], sort=False):
    g = g.sort_values("seed")
    seg = np.array(g["segment_returns"].tolist())
    acc = g["matching_accuracy"].mean()
    cfg = json.loads(g["config"].iloc[0])  # the config records adapt and gain_lr in every version
    print(f"| {schedule} | {method} | {cfg['adapt']}, K {cfg['k']}, gain step {cfg['gain_lr']:g} "
          f"| {len(g)} | {', '.join(f'{r:.0f}' for r in g['return'])} | {g['return'].mean():.0f} ± {g['return'].std():.0f} "
          f"| {' / '.join(f'{m:.0f}' for m in seg.mean(0))} | {', '.join(f'{x:.1f}' for x in g['final_x'])} "
          f"| {g['upright'].mean():.2f} | {g['n_components'].min()}–{g['n_components'].max()} "
          f"| {'–' if np.isnan(acc) else f'{acc:.2f}'} |")

"""Return, final x and upright share of every finished trial under a compare's trials/ folder
(also an interrupted one, which writes no results.parquet), mean ± std per schedule and method.

Usage: PYTHONPATH=. python docs/results/locomotion/session45/trials_table.py TRIALS_DIR
"""
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

rows = []
for summary in sorted(Path(sys.argv[1]).glob("*/summary.json")):
    s = json.loads(summary.read_text())
    steps = pq.read_table(summary.parent / "steps.parquet", columns=["x", "obs"]).to_pydict()
    pitch = np.array([o[2] for o in steps["obs"]])
    rows.append(dict(schedule=s["schedule"], method=s["method"], seed=s["seed"], ret=s["return"],
                     final_x=steps["x"][-1], upright=float((np.cos(pitch) > 0).mean())))
df = pd.DataFrame(rows)
print("| schedule | method | seeds | return | final x (m) | upright |\n|---|---|---|---|---|---|")
for (schedule, method), g in df.groupby(["schedule", "method"], sort=False):
    print(f"| {schedule} | {method} | {len(g)} | {g['ret'].mean():.0f} ± {g['ret'].std():.0f} | "
          f"{g['final_x'].mean():.1f} (max {g['final_x'].max():.1f}) | {g['upright'].mean():.2f} |")

"""Rows of the closed-loop comparison on alternate500 with --adapt gains (K 16, gain step 3):
per method and mixture, returns per seed, mean ± std, upright, components, matching, and MOLe's
return minus each other row's (95% bootstrap interval, paired over seeds).

    python docs/results/gains/matching/summarise.py LABEL=METHOD:RESULTS.parquet[,RESULTS.parquet] ...
"""

import sys

import numpy as np
import pandas as pd

from mole_cli.report.intervals import difference

rows = {}
for arg in sys.argv[1:]:
    label, _, spec = arg.partition("=")
    method, _, paths = spec.partition(":")
    df = pd.concat([pd.read_parquet(p) for p in paths.split(",")], ignore_index=True)
    df = df[df["method"] == method].sort_values("seed")
    rows[label] = df
print("| row | seeds | return per seed | mean ± std | segments 0-3 (mean) | final x (m) | upright | components | matching |")
print("|---|---|---|---|---|---|---|---|---|")
for label, g in rows.items():
    acc = g["matching_accuracy"].mean()
    print(f"| {label} | {len(g)} | {', '.join(f'{r:.0f}' for r in g['return'])} | "
          f"{g['return'].mean():.0f} ± {g['return'].std():.0f} | "
          f"{' / '.join(f'{m:.0f}' for m in np.array(g['segment_returns'].tolist()).mean(0))} | "
          f"{', '.join(f'{x:.1f}' for x in g['final_x'])} | "
          f"{', '.join(f'{u:.2f}' for u in g['upright'])} | {', '.join(str(int(c)) for c in g['n_components'])} | "
          f"{'–' if np.isnan(acc) else ', '.join(f'{a:.2f}' for a in g['matching_accuracy'])} |")
print()
per_seed = {label: dict(zip(g["seed"].astype(int), g["return"])) for label, g in rows.items()}
# Segment 2 is the return to the normal motors: where recalling a task's component should pay.
seg2 = {label: dict(zip(g["seed"].astype(int), (s[2] for s in g["segment_returns"]))) for label, g in rows.items()}
for a in rows:
    if not a.startswith("mole"):
        continue
    for b in rows:
        if b != a:
            print(f"- {a} − {b}: return {difference(per_seed[a], per_seed[b]).text()}; "
                  f"segment 2 {difference(seg2[a], seg2[b]).text()}")

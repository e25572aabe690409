"""The closed-loop table of gains.md (session 23): every method on one schedule with --adapt gains,
returns per seed, upright, components, matching, and MOLe's return minus each other method's
(95% bootstrap interval, paired over the seeds both have).

    python docs/results/gains/matching/alternate100-s23/summarise.py RESULTS.parquet [RESULTS.parquet ...]
"""

import sys

import numpy as np
import pandas as pd

from mole_cli.report.intervals import difference

df = pd.concat([pd.read_parquet(p) for p in sys.argv[1:]], ignore_index=True)
df = df.drop_duplicates(["method", "seed"], keep="last").sort_values(["method", "seed"])
order = [m for m in ("mole", "continued", "kshot", "mbrl-online", "mbrl") if m in set(df["method"])]
print("| method | seeds | return per seed | mean ± std | after the first switch (mean) | upright | flipped seeds | components | matching |")
print("|---|---|---|---|---|---|---|---|---|")
for m in order:
    g = df[df["method"] == m]
    after = np.array([sum(s[1:]) for s in g["segment_returns"]])
    acc = g["matching_accuracy"].mean()
    print(f"| {m} | {len(g)} | {', '.join(f'{r:.0f}' for r in g['return'])} | {g['return'].mean():.0f} ± {g['return'].std():.0f} | "
          f"{after.mean():.0f} | {', '.join(f'{u:.2f}' for u in g['upright'])} | {int((g['upright'] < 0.9).sum())} | "
          f"{', '.join(str(int(c)) for c in g['n_components'])} | "
          f"{'–' if m != 'mole' or np.isnan(acc) else ', '.join(f'{a:.2f}' for a in g['matching_accuracy'])} |")
print()
per_seed = {m: dict(zip(g["seed"].astype(int), g["return"])) for m, g in df.groupby("method")}
for m in order[1:]:
    print(f"- mole − {m}: return {difference(per_seed['mole'], per_seed[m]).text()}")

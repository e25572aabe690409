"""The closed-loop table of gains.md (session 23): every method on one schedule with --adapt gains,
returns per seed, upright, components, matching, and MOLe's return minus each other method's
(95% bootstrap interval, paired over the seeds both have).

    python docs/results/gains/matching/alternate100-s23/summarise.py RESULTS.parquet[:METHOD,...] ...

A ``:METHOD,...`` suffix keeps only those methods' rows of that file; a method's seed given twice
is an error.
"""

import sys

import numpy as np
import pandas as pd

from mole_cli.report.intervals import difference

frames = []
for arg in sys.argv[1:]:
    path, _, methods = arg.partition(":")
    frame = pd.read_parquet(path)
    frames.append(frame[frame["method"].isin(methods.split(","))] if methods else frame)
df = pd.concat(frames, ignore_index=True).sort_values(["method", "seed"])
if df.duplicated(["method", "seed"]).any():
    sys.exit(f"a method's seed is given twice: {df[df.duplicated(['method', 'seed'])][['method', 'seed']].values.tolist()}")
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

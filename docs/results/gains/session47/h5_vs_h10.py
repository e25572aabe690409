"""Every method adapting gains at H = 5 (session 47, bf16, Zen 5) against its H = 10 self (sessions
20-34, fp32, Zen 1/3), paired over seeds: return, return after the first switch, upright share."""
import sys

import pandas as pd

from mole_cli.report.intervals import difference

new = pd.read_parquet(sys.argv[1] if len(sys.argv) > 1 else "docs/results/paper/data/gains/cheetah-malfunction/results.parquet")
old = pd.read_parquet(sys.argv[2] if len(sys.argv) > 2 else "docs/results/paper/data/horizon10/gains-cheetah-malfunction/results.parquet")
print("| schedule | method | H = 5 | H = 10 | H5 − H10 (95%) | upright H5 / H10 |")
print("|---|---|---|---|---|---|")
for (schedule, method), a in new.groupby(["schedule", "method"]):
    b = old[(old.schedule == schedule) & (old.method == method)]
    d = difference(dict(zip(a.seed, a["return"])), dict(zip(b.seed, b["return"])))
    print(f"| {schedule} | {method} | {a['return'].mean():.0f} ± {a['return'].std():.0f} | "
          f"{b['return'].mean():.0f} ± {b['return'].std():.0f} | {d.text()} | "
          f"{a['upright'].mean():.2f} / {b['upright'].mean():.2f} |")

"""Each method's return with the gradient clip minus without it (paired over seeds, 95% bootstrap).

    python clip_gaps.py CLIPPED.parquet UNCLIPPED.parquet
"""
import sys

import pandas as pd

from mole_cli.report.intervals import difference

clipped, free = (pd.read_parquet(p) for p in sys.argv[1:3])
for m in sorted(set(clipped["method"]) & set(free["method"])):
    a = dict(clipped[clipped.method == m][["seed", "return"]].values.tolist())
    b = dict(free[free.method == m][["seed", "return"]].values.tolist())
    print(f"{m:12s} clip {[round(a[s]) for s in sorted(a)]}  none {[round(b[s]) for s in sorted(b)]}  "
          f"clip - none {difference(a, b).text()}")

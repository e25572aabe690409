"""Paired return gaps (95% bootstrap intervals, `mole_cli.report.claims.gap`) between the crawler's methods.

    python gaps.py results.parquet
"""
import sys

import pandas as pd

from mole_cli.report.claims import gap

df = pd.read_parquet(sys.argv[1])
pairs = [("mole", "continued"), ("mole", "kshot"), ("mole", "mbrl"), ("mole", "mbrl-online"),
         ("continued", "mbrl"), ("continued", "kshot"), ("mbrl", "kshot")]
for schedule in df["schedule"].unique():
    for a, b in pairs:
        g = gap(df, schedule, a, b)
        print(f"{schedule:<18} {a} − {b}: {g.mean:5.0f} [{g.lo:.0f}, {g.hi:.0f}] (paired, n = {g.n})")

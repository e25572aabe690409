"""The crawler's `crippled` schedule with every method adapting the actuator gains against the same
methods adapting the network, paired over seeds (two `mole compare` sweeps on one CPU).

usage: pair.py GAINS/results.parquet NETWORK/results.parquet
"""
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.report.intervals import difference  # noqa: E402

gains, network = (pd.read_parquet(p) for p in sys.argv[1:3])


def per_seed(df: pd.DataFrame, method: str) -> dict:
    return {int(r.seed): float(r["return"]) for _, r in df[df["method"] == method].iterrows()}


mbrl = per_seed(network, "mbrl")
print("| method | network (return ± std) | gains | gains − network | gains − mbrl (network) |")
print("|---|---|---|---|---|")
for method in ("mole", "kshot", "continued", "mbrl-online"):
    g, n = per_seed(gains, method), per_seed(network, method)
    sd = lambda x: pd.Series(list(x.values())).std()  # noqa: E731
    print(f"| {method} | {sum(n.values()) / len(n):.0f} ± {sd(n):.0f} | {sum(g.values()) / len(g):.0f} ± {sd(g):.0f} | "
          f"{difference(g, n).text(0)} | {difference(g, mbrl).text(0)} |")
print(f"| mbrl | {sum(mbrl.values()) / len(mbrl):.0f} ± {pd.Series(list(mbrl.values())).std():.0f} | – | – | – |")

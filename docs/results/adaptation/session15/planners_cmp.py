"""alternate500, seeds 0-2: CEM (main runs) vs random shooting vs MPPI, ours otherwise."""
import sys
import pandas as pd
src = {"cem": "docs/results/paper/data/cheetah-malfunction/results.parquet",
       "rs": "docs/results/adaptation/session14/ablation-rs/results.parquet",
       "mppi": sys.argv[1]}
rows = []
for planner, path in src.items():
    d = pd.read_parquet(path)
    d = d[(d.schedule == "alternate500") & d.seed.isin([0, 1, 2]) & d.method.isin(["mole", "continued", "mbrl"])]
    for m, g in d.groupby("method"):
        segs = pd.DataFrame(g.segment_returns.tolist())
        rows.append(dict(planner=planner, method=m, n=len(g), ret=f"{g['return'].mean():.0f} ± {g['return'].std():.0f}",
                         per_seed=" / ".join(f"{v:.0f}" for v in g.sort_values('seed')['return']),
                         upright=" / ".join(f"{v:.2f}" for v in g.sort_values('seed')['upright']),
                         seg0=f"{segs[0].mean():.0f}", matching=f"{g.matching_accuracy.mean():.2f}" if m == "mole" else ""))
t = pd.DataFrame(rows).sort_values(["method", "planner"])
print("| " + " | ".join(t.columns) + " |\n|" + "---|" * len(t.columns))
for r in t.itertuples(index=False):
    print("| " + " | ".join(map(str, r)) + " |")

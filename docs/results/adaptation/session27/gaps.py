"""MOLe's return minus each baseline's (95% paired bootstrap) and its matching accuracy, from results.parquet."""
import sys

import pandas as pd

from mole_cli.report.claims import per_seed, runs
from mole_cli.report.intervals import difference

df = pd.read_parquet(sys.argv[1])
for schedule in sorted(set(df["schedule"])):
    print(f"## {schedule}")
    for m in sorted(set(df["method"])):
        r = runs(df, schedule, m)
        print(f"{m:12s} return {r['return'].mean():8.1f} ± {r['return'].std(ddof=1):6.1f}  (n={len(r)})  "
              f"final x {r['final_x'].mean() if 'final_x' in r else float('nan'):6.2f}  "
              f"matching {r['matching_accuracy'].mean():.2f}  components {r['n_components'].min()}-{r['n_components'].max()}")
    mole = per_seed(df, schedule, "mole")
    for m in sorted(set(df["method"]) - {"mole"}):
        print(f"mole - {m:12s} {difference(mole, per_seed(df, schedule, m)).text()}")

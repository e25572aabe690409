"""Anchored MOLe on terrain against unanchored MOLe and k-shot run on the same CPU and code.

Usage: PYTHONPATH=. python docs/results/adaptation/session42/terrain.py MAIN ANCHORED CONTROL_MOLE CONTROL_KSHOT [CONTROL_MBRL]

MAIN is the published terrain compare (docs/results/paper/data/cheetah-slopes/results.parquet);
the others are compares holding that method (each argument may list several results files,
comma-separated), same preset, horizon, precision and seeds.
Prints, per schedule: each run's per-seed returns and final x, mean ± std, and paired differences
(95% bootstrap intervals) of the anchored MOLe against the same-machine controls.
"""

import statistics
import sys

import pandas as pd

from mole_cli.report.claims import per_seed, runs
from mole_cli.report.intervals import difference


def read(arg: str) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in arg.split(",")], ignore_index=True)


main, anchored, control, kshot = (read(a) for a in sys.argv[1:5])
mbrl = read(sys.argv[5]) if len(sys.argv) > 5 else None
sets = [("MOLe, published (Intel, AMX bf16)", main, "mole"), ("k-shot, published", main, "kshot"),
        ("MOLe, this CPU", control, "mole"), ("k-shot, this CPU", kshot, "kshot"),
        ("MOLe anchored 0.1, this CPU", anchored, "mole")]
if mbrl is not None:
    sets[4:4] = [("mbrl, published", main, "mbrl"), ("mbrl, this CPU", mbrl, "mbrl")]
for schedule in dict.fromkeys(anchored["schedule"]):
    print(f"\n{schedule}")
    print("| run | returns by seed | mean ± std | final x (m) |")
    print("|---|---|---|---|")
    for name, df, method in sets:
        rows = runs(df, schedule, method).sort_values("seed")
        r = rows["return"].tolist()
        if not r:
            continue
        print(f"| {name} | {', '.join(f'{x:.0f}' for x in r)} | {statistics.mean(r):.0f} ± "
              f"{statistics.stdev(r):.0f} | {', '.join(f'{x:.1f}' for x in rows['final_x'])} |")
    a = per_seed(anchored, schedule, "mole")
    for name, other in (("anchored − MOLe, this CPU", per_seed(control, schedule, "mole")),
                        ("anchored − k-shot, this CPU", per_seed(kshot, schedule, "kshot")),
                        *([("anchored − mbrl, this CPU", per_seed(mbrl, schedule, "mbrl"))]
                          if mbrl is not None and not runs(mbrl, schedule, "mbrl").empty else []),
                        ("MOLe − k-shot, this CPU", None)):
        if other is None:
            print(f"- {name}: {difference(per_seed(control, schedule, 'mole'), per_seed(kshot, schedule, 'kshot')).text()}")
        else:
            print(f"- {name}: {difference(a, other).text()}")

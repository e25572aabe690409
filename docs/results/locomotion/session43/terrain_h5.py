"""The terrain rows at the cheetah's 5-step horizon against the same methods and seeds at 10.

Usage: PYTHONPATH=. python docs/results/locomotion/session43/terrain_h5.py H5 H10_PUBLISHED H10_SAME_CPU

H5 is the terrain compare at horizon 5 (docs/results/paper/data/cheetah-slopes/results.parquet),
H10_PUBLISHED the edition before it (Intel with AMX, bf16: horizon10/cheetah-slopes/), and
H10_SAME_CPU the horizon-10 reruns made on the CPU the H5 rows ran on (comma-separated results
files, docs/results/adaptation/session42/). Per schedule and method: each setting's return
(upright share), and H5 − H10 paired over seeds, against the same CPU where it was rerun, so
that the difference holds the horizon alone.
"""

import sys

import pandas as pd

from mole_cli.report.claims import paired_rows


def read(arg: str) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in arg.split(",")], ignore_index=True)


h5, published, same_cpu = (read(a) for a in sys.argv[1:4])
for label, h10 in (("H = 10 on the CPU of the H = 5 rows", same_cpu), ("H = 10 published (another CPU)", published)):
    print(f"\n{label}\n")
    print("| schedule | method | H = 10: return (upright) | H = 5: return (upright) | H5 − H10 (95%, paired) |")
    print("|---|---|---|---|---|")
    print("\n".join(paired_rows(h10, h5)))

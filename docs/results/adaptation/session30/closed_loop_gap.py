"""k-shot minus the unadapted prior from a `closed-loop --json` file: paired over task x seed.

    .venv/bin/python docs/results/adaptation/session30/closed_loop_gap.py closed-loop-crawler-cripple.json
"""
import json
import sys

import numpy as np

from mole_cli.report.intervals import difference

rows = json.load(open(sys.argv[1]))
by = {v: {(r["task"], r["seed"]): r for r in rows if r["variant"] == v} for v in ("kshot", "unadapted")}
keys = sorted(by["kshot"])
pair = {i: key for i, key in enumerate(keys)}
for v in ("kshot", "unadapted"):
    rets = [by[v][k]["ret"] for k in keys]
    dist = [by[v][k]["distance"] for k in keys]
    print(f"{v:>9}: return {np.mean(rets):7.1f} ± {np.std(rets, ddof=1):6.1f}, distance {np.mean(dist):5.2f} m "
          f"({min(dist):.2f}-{max(dist):.2f}) over {len(rets)} trials")
gap = difference({i: by["kshot"][k]["ret"] for i, k in pair.items()}, {i: by["unadapted"][k]["ret"] for i, k in pair.items()})
print(f"k-shot - unadapted: {gap.text(1)}")
for task in sorted({k[0] for k in keys}):
    ks = [k for k in keys if k[0] == task]
    d = np.mean([by["kshot"][k]["ret"] - by["unadapted"][k]["ret"] for k in ks])
    print(f"task {task} {by['kshot'][ks[0]]['params']}: k-shot - unadapted {d:+.1f} "
          f"(k-shot {np.mean([by['kshot'][k]['ret'] for k in ks]):.1f}, "
          f"unadapted {np.mean([by['unadapted'][k]['ret'] for k in ks]):.1f})")

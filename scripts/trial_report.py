"""Summarise a directory of trial runs (one subdirectory each) as Markdown tables.

Usage: python scripts/trial_report.py RUNS_DIR
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mole_cli.report.analysis import segment_components, task_matching


def main(root: Path) -> None:
    runs = sorted(p for p in root.iterdir() if (p / "summary.json").exists())
    by = defaultdict(list)
    for run in runs:
        s = json.loads((run / "summary.json").read_text())
        df = pq.read_table(run / "steps.parquet").to_pandas()
        acc, mapping = task_matching(list(df["task"]), list(df["active"]))
        seg = segment_components(df["segment"], df["active"])
        s.update(acc=acc, mapping=mapping, seg=seg, ms=float(df["step_ms"].median()),
                 created=int(df["created"].sum()), speed=(df["x"].iloc[-1] - df["x"].iloc[0]) / len(df))
        by[(s["schedule"], s["method"])].append(s)
    print("| schedule | method | seeds | return (mean ± std) | segment returns (mean) | final components | median ms/step |")
    print("|---|---|---|---|---|---|---|")
    for (sched, method), rows in sorted(by.items()):
        r = np.array([x["return"] for x in rows])
        segs = np.mean([x["segment_returns"] for x in rows], axis=0)
        comps = [x["n_components"] for x in rows]
        print(f"| {sched} | {method} | {len(rows)} | {r.mean():.1f} ± {r.std():.1f} | "
              f"{', '.join(f'{v:.0f}' for v in segs)} | {comps} | {np.mean([x['ms'] for x in rows]):.0f} |")
    print()
    print("| schedule | seed | components | created | matching accuracy | task -> component | planning component per segment |")
    print("|---|---|---|---|---|---|---|")
    for (sched, method), rows in sorted(by.items()):
        if method != "mole":
            continue
        for x in rows:
            print(f"| {sched} | {x['seed']} | {x['n_components']} | {x['created']} | {x['acc']:.2f} | "
                  f"{x['mapping']} | {x['seg']} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]))

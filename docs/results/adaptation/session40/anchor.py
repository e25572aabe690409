"""Anchored online steps (``--online-anchor``) against the unanchored main runs, paired over seeds.

Usage: PYTHONPATH=. python docs/results/adaptation/session40/anchor.py MAIN_RESULTS ANCHORED_RESULTS...

MAIN_RESULTS is the motor-malfunction compare of docs/results/paper/data/ (anchor 0, the paper's
step); each ANCHORED_RESULTS a compare of `mole` and/or `continued` with an anchor, same preset,
seeds and horizon. Prints, per schedule and method: the return, segment 0 (normal motors, the
task the prior knows), the return after the first switch, and the anchored return minus the same
method unanchored and minus k-shot, each with its 95% bootstrap interval.
"""

import sys

import pandas as pd

from mole_cli.report.claims import fmt, per_seed, runs
from mole_cli.report.intervals import difference
from mole_cli.report.tables import after_first_switch


def by_seed(df: pd.DataFrame, schedule: str, method: str, part: str) -> dict[int, float]:
    rows = runs(df, schedule, method)
    if part == "return":
        return per_seed(df, schedule, method)
    pick = (lambda s: float(s[0])) if part == "seg0" else after_first_switch
    return {int(s): pick(r) for s, r in zip(rows["seed"], rows["segment_returns"])}


main = pd.read_parquet(sys.argv[1])
print("| schedule | method | anchor | seeds | return | segment 0 | after the first switch | upright "
      "| − same method, anchor 0 | − k-shot |")
print("|---|---|---|---|---|---|---|---|---|---|")
for path in sys.argv[2:]:
    df = pd.read_parquet(path)
    anchor = float(df["online_anchor"].iloc[0])
    for schedule in dict.fromkeys(df["schedule"]):
        for method in ("mole", "continued"):
            rows = runs(df, schedule, method)
            if rows.empty:
                continue
            cells = [fmt(sum(by_seed(df, schedule, method, p).values()) / len(rows))
                     for p in ("return", "seg0", "after")]
            diffs = [difference(per_seed(df, schedule, method), per_seed(main, schedule, m)).text()
                     if not runs(main, schedule, m).empty else "–" for m in (method, "kshot")]
            print(f"| {schedule} | {method} | {anchor:g} | {len(rows)} | {' | '.join(cells)} | "
                  f"{rows['upright'].mean():.2f} | {' | '.join(diffs)} |")

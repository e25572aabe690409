"""How far the crawler walked and where it faced, per schedule and method, from its trials'
steps.parquet: the numbers behind the crawler note of docs/RESULTS.md.

Usage: python -m mole_cli.diagnostics.heading TRIALS_DIR   (e.g. runs/results-paper/crawler-cripple/trials)

Per trial: walked = Σ vel_forward · dt (distance along the torso's own forward axis), net = the
centre of mass's progress along the commanded heading, facing = share of steps whose yaw is within
45° of the commanded heading, final yaw (degrees, relative to the command).
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from tasks.crawler import CONTROL_DT, OBS_NAMES, TASKS

COL = {n: OBS_NAMES.index(n) for n in ("com_x", "com_y", "yaw_sin", "yaw_cos", "vel_forward")}


def trial_numbers(run: Path, dt: float) -> dict[str, float]:
    df = pq.read_table(run / "steps.parquet", columns=["obs", "task"]).to_pandas()
    obs = np.stack(df["obs"].to_numpy())
    heading = np.array([float(TASKS[t].command.get("heading", 0.0)) if t in TASKS else 0.0 for t in df["task"]])
    yaw = np.arctan2(obs[:, COL["yaw_sin"]], obs[:, COL["yaw_cos"]])
    rel = np.angle(np.exp(1j * (yaw - heading)))
    step = np.diff(obs[:, [COL["com_x"], COL["com_y"]]], axis=0)
    net = float((step[:, 0] * np.cos(heading[1:]) + step[:, 1] * np.sin(heading[1:])).sum())
    return dict(walked=float(obs[:, COL["vel_forward"]].sum() * dt), net=net,
                facing=float((np.abs(rel) < np.pi / 4).mean()), final_yaw=float(np.degrees(rel[-1])))


def main(root: Path) -> None:
    by: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for run in sorted(p for p in root.iterdir() if (p / "summary.json").exists()):
        s = json.loads((run / "summary.json").read_text())
        by[(s["schedule"], s["method"])].append(trial_numbers(run, CONTROL_DT))
    print("| schedule | method | trials | walked (m) | net along heading (m) | facing the heading | final yaw (deg) |")
    print("|---|---|---|---|---|---|---|")
    for (sched, method), rows in sorted(by.items()):
        mean = {k: np.mean([r[k] for r in rows]) for k in rows[0]}
        yaws = ", ".join(f"{r['final_yaw']:.0f}" for r in rows)
        print(f"| {sched} | {method} | {len(rows)} | {mean['walked']:.1f} | {mean['net']:.1f} | "
              f"{mean['facing']:.0%} | {yaws} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]))

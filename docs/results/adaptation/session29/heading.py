"""Where each crawler trial faced: heading error every 250 steps, the share of steps within 45° of the commanded heading.

    python heading.py TRIALS_DIR [TRIALS_DIR ...]

Reads each trial's config.json (its schedule) and steps.parquet (observation columns named by
`tasks.crawler.OBS_NAMES`, the segment in force per step); the commanded heading of a segment is
its task's `heading` command (0 unless the task turns).
"""
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

import tasks
from tasks.crawler import OBS_NAMES

YAW_SIN, YAW_COS, UP_Z, COM_Y = (OBS_NAMES.index(n) for n in ("yaw_sin", "yaw_cos", "up_z", "com_y"))
for root in sys.argv[1:]:
    for d in sorted(Path(root).glob("*")):
        if not (d / "steps.parquet").exists():
            continue
        schedule = tasks.ENVS["crawler"].schedule(json.loads((d / "config.json").read_text())["schedule"])
        steps = pd.read_parquet(d / "steps.parquet", columns=["obs", "x", "segment"])
        obs = np.stack(steps["obs"].to_numpy())
        heading = np.array([schedule.segments[s].task.command.get("heading", 0.0) for s in steps["segment"]])
        yaw = np.arctan2(obs[:, YAW_SIN], obs[:, YAW_COS])
        error = np.degrees(np.angle(np.exp(1j * (yaw - heading))))
        within = float(np.mean(np.abs(error) < 45.0))
        print(f"{d.name:<40} within 45°: {within:4.2f}  final x {steps['x'].iloc[-1]:5.2f} y {obs[-1, COM_Y]:6.2f}  "
              f"min up_z {obs[:, UP_Z].min():4.2f}  error every 250: {' '.join(f'{e:4.0f}' for e in error[::250])}")

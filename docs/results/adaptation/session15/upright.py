import json, sys
from pathlib import Path
import numpy as np, pandas as pd
import tasks
for d in sorted(Path(sys.argv[1]).glob("*/summary.json")):
    s = json.loads(d.read_text()); st = pd.read_parquet(d.parent / "steps.parquet", columns=["obs"])
    up = tasks.ENVS[s["env"]].env_class.upright(np.stack(st["obs"].to_numpy()))
    print(f"{d.parent.name}: return {s['return']:.0f}, segments {[round(v) for v in s['segment_returns']]}, upright {up.mean():.2f}, first flip {int(np.argmin(up)) if not up.all() else -1}")

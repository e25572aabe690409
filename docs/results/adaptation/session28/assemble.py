"""One results.parquet (the `mole compare` columns plus `variant`) from finished trial directories.

    python assemble.py OUT.parquet VARIANT=DIR [VARIANT=DIR ...]

A DIR is a trial's directory, or a sweep's (its trials/* are taken). The session-28 crawler runs
were several sweeps and single trials (seeds 3-4 added later), hence this instead of one compare.
"""
import sys
from pathlib import Path

import pandas as pd

from mole_cli.stages.sweep_results import Trial, _trial_row
from mole_cli.stages.trial import load_trial_config

rows = []
for item in sys.argv[2:]:
    variant, _, path = item.partition("=")
    path = Path(path)
    dirs = sorted((path / "trials").glob("*")) if (path / "trials").is_dir() else [path]
    for d in dirs:
        if (d / "summary.json").exists():
            rows.append({"variant": variant, **_trial_row(Trial(load_trial_config(d), d))})
df = pd.DataFrame(rows)
df.to_parquet(sys.argv[1], index=False)
print(df.groupby(["variant", "method"])["seed"].apply(sorted).to_string())

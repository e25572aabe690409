"""The crawler-cripple edition on the shipped prior: this session's compare plus session 28's clipped alternate500.

    python publish_crawler.py COMPARE_DIR ALTERNATE500.parquet DEST

COMPARE_DIR is a finished (or interrupted) `mole compare` directory of the crawler's `crippled` and
`walk-turn-cripple`; its finished trials are read from their directories, so an interrupted compare
contributes what it finished. ALTERNATE500.parquet is session 28's `alternate500-results.parquet`,
of which the `clip3` rows (the crawler's default clip, 5 seeds x 5 methods) are kept. DEST gets
results.parquet, summary.md and provenance.json, as `scripts/reproduce.sh publish` writes them.
"""
import json
import sys
from pathlib import Path

import pandas as pd

from mole_cli.report.tables import summary_markdown
from mole_cli.stages.sweep_results import Trial, _trial_row, write_results
from mole_cli.stages.trial import load_trial_config

compare, alternate, dest = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
rows = [_trial_row(Trial(load_trial_config(d), d)) for d in sorted((compare / "trials").glob("*"))
        if (d / "summary.json").exists()]
new = pd.DataFrame([r for r in rows if r is not None])
old = pd.read_parquet(alternate)
old = old[old["variant"] == "clip3"].drop(columns="variant")
assert set(old["schedule"]) == {"alternate500"} and not set(new["schedule"]) & {"alternate500"}
df = pd.concat([new, old], ignore_index=True)
order = {s: i for i, s in enumerate(["crippled", "alternate500", "walk-turn-cripple"])}
methods = {m: i for i, m in enumerate(["mole", "kshot", "continued", "mbrl", "mbrl-online"])}
df = df.sort_values(["schedule", "method", "seed"], key=lambda c: c.map(order) if c.name == "schedule"
                    else c.map(methods) if c.name == "method" else c, ignore_index=True)
df["max_grad_norm"] = df["max_grad_norm"].astype(float)
# mbrl never steps online: session 28 kept session 27's seeds 0-2 of it, recorded before the clip existed
assert (df["max_grad_norm"].eq(3.0) | df["method"].eq("mbrl")).all(), "every trial that steps online clips at 3"
model = df["prior"].where(~df["method"].isin(["mbrl", "mbrl-online"]), df["plain"])  # the file each trial planned with
assert model.map(lambda p: Path(p).parent.name).eq("crawler-cripple").all(), "every trial used a shipped crawler file"

dest.mkdir(parents=True, exist_ok=True)
sweep = json.loads((compare / "compare.json").read_text())
write_results(df, dest / "results.parquet", {**sweep, "schedules": "crippled,alternate500,walk-turn-cripple"})
title = f"mole compare: crawler, {len(df)} trials (alternate500 from session 28)"
(dest / "summary.md").write_text(summary_markdown(df, title, 0))
summary = json.loads((compare / df["run_dir"].iloc[0] / "summary.json").read_text())
info = Path("/proc/cpuinfo").read_text().splitlines()
cpu = next((line.split(":", 1)[1].strip() for line in info if line.startswith("model name")), "unknown")
(dest / "provenance.json").write_text(json.dumps({**summary, "cpu": cpu}, indent=1, sort_keys=True))
print(df.groupby(["schedule", "method"], sort=False)["return"].agg(["count", "mean", "std"]).round(0).to_string())

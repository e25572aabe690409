"""Run the gains stage's k-shot and mbrl trials for seeds 3-4 and join them to the published table.

The stage's other 42 trials are published in docs/results/paper/data/gains/cheetah-malfunction/;
their trial directories were not kept, so `mole compare --seeds 5` would rerun them. This plans
the stage's own sweep (its recorded compare.json), keeps the missing seeds, runs them, checks
each new trial's config against a published one of the same schedule and method (seed and paths
apart), and rewrites results.parquet and summary.md with all 50 rows.

usage: extend.py OUT [WORKERS]
"""
import json
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.report.tables import summary_markdown
from mole_cli.runtime import atomic_write_bytes
from mole_cli.stages.compare import plan_sweep, run_sweep, unfinished
from mole_cli.stages.sweep_results import collect_results, write_results

PUB = ROOT / "docs/results/paper/data/gains/cheetah-malfunction"


def comparable(config: str) -> dict:
    cfg = json.loads(config)
    return {k: v for k, v in cfg.items() if k not in ("seed", "prior", "plain")}


def main() -> None:
    out = Path(sys.argv[1])
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    sweep = json.loads((PUB / "compare.json").read_text())
    published = pd.read_parquet(PUB / "results.parquet")
    trials = plan_sweep(env=sweep["env"], schedules=sweep["schedules"], methods=sweep["methods"], seeds=sweep["seeds"],
                        steps=sweep["steps"], out=out, preset=sweep["preset"], prior=None, plain=None,
                        precision=sweep["precision"], mixture=sweep["mixture"], device=sweep["device"],
                        settings=sweep["settings"])
    have = set(zip(published.schedule, published.method, published.seed))
    missing = [t for t in trials if (t.config.schedule, t.config.method, t.config.seed) not in have]
    print(f"{len(trials)} trials in the stage, {len(have)} published, {len(missing)} to run", flush=True)
    _, failures = run_sweep(unfinished(missing), workers, sweep["threads"], "pool", None)
    if failures:
        sys.exit(f"{len(failures)} failed: {failures}")
    new = collect_results(missing)
    for _, row in new.iterrows():
        ref = published[(published.schedule == row.schedule) & (published.method == row.method)].iloc[0]
        assert comparable(row.config) == comparable(ref.config), (row.run_dir, row.config, ref.config)
        for key in ("prior", "plain"):
            assert Path(json.loads(row.config)[key]).name == Path(json.loads(ref.config)[key]).name
    order = {(t.config.schedule, t.config.method, t.config.seed): i for i, t in enumerate(trials)}
    df = pd.concat([published, new], ignore_index=True)
    df = df.iloc[sorted(range(len(df)), key=lambda i: order[(df.schedule[i], df.method[i], df.seed[i])])]
    df = df.reset_index(drop=True)
    meta = json.loads(pq.read_schema(PUB / "results.parquet").metadata[b"mole.compare"])
    meta["parts"].append({"methods": "kshot,mbrl", "schedules": sweep["schedules"], "seeds": "3-4"})
    meta["methods"] = sweep["methods"]
    write_results(df, PUB / "results.parquet", meta)
    parts = "; ".join(f"{p['methods']} on {p['schedules']}, "
                      + (f"{p['seeds']} seeds" if isinstance(p["seeds"], int) else f"seeds {p['seeds']}")
                      for p in meta["parts"])
    title = f"mole compare: {sweep['env']}, {len(df)} trials adapting gains, in parts: {parts}"
    atomic_write_bytes(PUB / "summary.md", summary_markdown(df, title, len(trials) - len(df)).encode())
    print(new[["schedule", "method", "seed", "return", "upright", "final_x", "wall_s"]].to_string(index=False))
    print(f"{len(df)} rows written to {PUB}")


if __name__ == "__main__":
    main()

"""MOLe's stream settings tried on validation streams (97-99, or 90-99 for the tune10 rounds;
never the test streams 0-4).

    python docs/results/stream/tuning/tune.py MODELS_DIR ROUND OUT.json

MODELS_DIR holds prior.safetensors and plain.safetensors from `mole stream meta-train`; ROUND
is one of the grids below (tune1..tune6 wrote tune.json, tune2.json, ... tune6.json here;
tune10 to tune12b wrote tune10.json ... tune12b.json).
"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from mole_cli.stream.generate import stream, write_table
from mole_cli.stream.run import run_stream
from mole_cli.stream.table import read_table

BASE = dict(lr=0.01, sigma2=0.03, proposal_steps=5, proposal_lr=0.1)  # session 11's choice
GRIDS = {
    "tune1": [dict()] + [dict(score_window=sw, active_rule=rule, sigma2=s2, alpha=a) for sw in (None, 32)
                         for rule in ("loss", "posterior") for s2 in (0.03, 0.1) for a in (1.0, 0.01)],
    "tune2": [dict(sigma2=s2, score_window=sw, proposal_steps=ps) for s2 in (0.01, 0.02) for sw in (None, 8)
              for ps in (5, 10)] + [dict(score_window=8), dict(proposal_steps=10)],
    "tune3": [dict(lr=lr, proposal_lr=pl) for lr in (0.003, 0.001) for pl in (0.1, 0.2)]
             + [dict(alpha=10.0), dict(lr=0.003, alpha=10.0)],
    "tune4": [dict(score_window=sw, proposal_window=16, sigma2=s2, alpha=a) for sw in (2, 4) for s2 in (0.1, 0.3)
              for a in (1.0, 0.01)],
    "tune5": [dict(k=k, score_window=sw) for k in (32, 64) for sw in (None, 16)]
             + [dict(k=32, score_window=16, proposal_window=16)],
    "tune6": [dict(k=32, score_window=16, sigma2=0.1), dict(k=32, score_window=16, alpha=0.1),
              dict(k=32, score_window=24), dict(k=48, score_window=24), dict(k=48, score_window=32),
              dict(k=32, score_window=16, sigma2=0.1, alpha=0.1)],
    # Ten validation streams (seeds 90-99): session 11's and 12's choices and their neighbours.
    "tune10": [dict(), dict(k=32, score_window=16, alpha=0.1), dict(k=32, score_window=16),
               dict(k=32, score_window=16, alpha=0.1, active_rule="posterior"),
               dict(k=32, score_window=16, alpha=0.1, proposal_steps=10),
               dict(k=32, score_window=16, alpha=0.1, sigma2=0.02), dict(k=32, score_window=16, alpha=0.01)],
    "tune10b": [dict(k=32, score_window=16, alpha=0.1, lr=0.005), dict(k=32, score_window=16, alpha=0.1, sigma2=0.05),
                dict(k=32, score_window=16, alpha=0.1, proposal_lr=0.2), dict(k=48, score_window=24, alpha=0.1)],
    # The M step held out of the E step's window (`holdout`), around session 12's choice; that
    # choice and α 0.01 first, rerun on this CPU as the reference (session 17: the first four
    # ran; holdout split every stream into 16-36 components, so the round stopped there).
    "tune11": [dict(k=32, score_window=16, alpha=0.1), dict(k=32, score_window=16, alpha=0.01),
               dict(k=32, score_window=16, alpha=0.1, holdout=True), dict(k=32, score_window=16, alpha=0.01, holdout=True)],
    # holdout with a wider likelihood (σ²), since the out-of-sample E step no longer favours the incumbent.
    "tune11b": [dict(k=32, score_window=16, alpha=0.01, holdout=True, sigma2=s2) for s2 in (0.1, 0.3)]
               + [dict(k=32, score_window=16, alpha=0.001, holdout=True, sigma2=0.1)],
    # A CUSUM change detector on the planning component's one-step-ahead error (`detector=cusum`):
    # on an alarm it rolls the component back to the change point and holds it out of the M step.
    "tune12": [dict(k=32, score_window=16, alpha=0.01)]
              + [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_threshold=h, cusum_ratio=3.0)
                 for h in (10.0, 20.0, 40.0)],
    "tune12b": [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_threshold=20.0, cusum_ratio=c,
                     cusum_rate=r) for c, r in ((2.0, 0.05), (5.0, 0.05), (3.0, 0.01), (3.0, 0.02))],
    "tune13": [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_threshold=h, cusum_ratio=c,
                    cusum_rate=r) for h, c, r in ((20.0, 5.0, 0.01), (15.0, 5.0, 0.05))],
    "tune13b": [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_threshold=h, cusum_ratio=c,
                     cusum_rate=r) for h, c, r in ((20.0, 8.0, 0.05), (30.0, 5.0, 0.05))],
    # The hold from the alarm (K steps) instead of from the change-point estimate (tune12, tune13).
    "tune14": [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_threshold=20.0, cusum_ratio=5.0)],
    "tune14b": [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_threshold=20.0, cusum_ratio=3.0,
                     cusum_rate=0.01)],
    "tune15": [dict(k=32, score_window=16, alpha=0.01, detector="cusum", cusum_relative=True)],
}
#: Validation stream seeds per round (never the test streams 0-4); rounds not listed use 97-99.
SEEDS = {name: range(90, 100) for name in ("tune10", "tune10b", "tune11", "tune11b", "tune12", "tune12b", "tune13", "tune13b", "tune14", "tune14b", "tune15")}


def main(models: Path, grid: str, out: Path) -> None:
    torch.set_num_threads(1)
    streams = []
    for seed in SEEDS.get(grid, (97, 98, 99)):
        path = out.parent / f"val-s{seed}.parquet"
        if not path.exists():
            write_table(stream("friedman", 2000, seed), path)
        streams.append(read_table(path, "y", None, "regime"))
    rows = []
    for setting in GRIDS[grid]:
        k = setting.get("k")
        mixture = {**BASE, **{key: v for key, v in setting.items() if v is not None and key != "k"}}
        summaries = []
        for table in streams:
            with tempfile.TemporaryDirectory() as tmp:
                summaries.append(run_stream(table, "mole", models / "prior.safetensors", models / "plain.safetensors",
                                            Path(tmp) / "run", mixture=mixture, k=k))
        rows.append(dict(settings={**mixture, "k": k}, rmse=float(np.mean([s["rmse"] for s in summaries])),
                         matching=float(np.mean([s["matching_accuracy"] for s in summaries])),
                         per_stream=[s["matching_accuracy"] for s in summaries],
                         comps=[s["n_components"] for s in summaries]))
        print(json.dumps(rows[-1]), flush=True)
        out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3]))

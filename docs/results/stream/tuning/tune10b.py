"""MOLe's stream settings on ten validation streams (seeds 90-99; never the test streams 0-4)."""
import json, sys, tempfile
from pathlib import Path
import numpy as np, torch
from mole_cli.stream.generate import stream, write_table
from mole_cli.stream.run import run_stream
from mole_cli.stream.table import read_table

BASE = dict(lr=0.01, sigma2=0.03, proposal_steps=5, proposal_lr=0.1)
GRID = [dict(k=32, score_window=16, alpha=0.1, lr=0.005), dict(k=32, score_window=16, alpha=0.1, sigma2=0.05),
        dict(k=32, score_window=16, alpha=0.1, proposal_lr=0.2), dict(k=48, score_window=24, alpha=0.1)]
models, out = Path(sys.argv[1]), Path(sys.argv[2])
torch.set_num_threads(1)
streams = []
for seed in range(90, 100):
    path = out.parent / f"val-s{seed}.parquet"
    if not path.exists():
        write_table(stream("friedman", 2000, seed), path)
    streams.append(read_table(path, "y", None, "regime"))
rows = []
for setting in GRID:
    k = setting.get("k")
    mixture = {**BASE, **{key: v for key, v in setting.items() if key != "k"}}
    s = []
    for table in streams:
        with tempfile.TemporaryDirectory() as tmp:
            s.append(run_stream(table, "mole", models / "prior.safetensors", models / "plain.safetensors",
                                Path(tmp) / "run", mixture=mixture, k=k))
    rows.append(dict(settings={**mixture, "k": k}, rmse=float(np.mean([x["rmse"] for x in s])),
                     matching=float(np.mean([x["matching_accuracy"] for x in s])),
                     per_stream=[round(x["matching_accuracy"], 3) for x in s], comps=[x["n_components"] for x in s]))
    print(json.dumps(rows[-1]), flush=True)
    out.write_text(json.dumps(rows, indent=1))

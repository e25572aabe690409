"""Tune MOLe's stream settings on validation streams 97-99 (never the test streams 0-4)."""
import itertools, json, sys, tempfile
from pathlib import Path
import numpy as np, torch
from mole_cli.stream.generate import stream, write_table
from mole_cli.stream.table import read_table
from mole_cli.stream.run import run_stream
torch.set_num_threads(1)
D = Path("/work/exp/s12/stream")
M = Path("/work/exp/s11/stream/models")
vals = []
for s in (97, 98, 99):
    p = D / f"val-s{s}.parquet"
    if not p.exists():
        write_table(stream("friedman", 2000, s), p)
    vals.append(read_table(p, "y", None, "regime"))
base = dict(lr=0.01, sigma2=0.03, proposal_steps=5, proposal_lr=0.1)
grid = [dict(score_window=sw, proposal_window=16, sigma2=s2, alpha=al) for sw in (2, 4) for s2 in (0.1, 0.3) for al in (1.0, 0.01)]
out = []
for g in grid:
    mix = {**base, **{k: v for k, v in g.items() if v is not None}}
    rm, ma, nc = [], [], []
    for i, t in enumerate(vals):
        with tempfile.TemporaryDirectory() as tmp:
            s = run_stream(t, "mole", M / "prior.safetensors", M / "plain.safetensors", Path(tmp) / "r", mixture=mix)
        rm.append(s["rmse"]); ma.append(s["matching_accuracy"]); nc.append(s.get("n_components"))
    row = dict(settings=mix, rmse=float(np.mean(rm)), matching=float(np.mean(ma)), per_stream=ma, comps=nc)
    out.append(row); print(json.dumps(row), flush=True)
    json.dump(out, open(D / sys.argv[1], "w"), indent=1)

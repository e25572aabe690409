"""k-shot with N steps per time step against session 30's k-shot (1 step) and unadapted prior, paired
over the held-out task x seed pairs (the same trials: same tasks, seeds and CPU kind).

usage: kshot_steps_gap.py NEW.json [OLD.json]
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.report.intervals import difference

new = json.load(open(sys.argv[1]))
old = json.load(open(sys.argv[2] if len(sys.argv) > 2 else ROOT / "docs/results/adaptation/closed-loop-crawler-cripple.json"))
key = lambda r: r["task"] * 100 + r["seed"]  # noqa: E731
runs = {"kshot N steps": {key(r): r["ret"] for r in new if r["variant"] == "kshot"},
        "kshot 1 step": {key(r): r["ret"] for r in old if r["variant"] == "kshot"},
        "unadapted": {key(r): r["ret"] for r in old if r["variant"] == "unadapted"}}
dist = {key(r): r["distance"] for r in new if r["variant"] == "kshot"}
for r in sorted(new, key=key):
    k = key(r)
    print(f"task {r['task']} seed {r['seed']}: N steps {r['ret']:8.1f} ({dist[k]:5.2f} m)   1 step "
          f"{runs['kshot 1 step'].get(k, float('nan')):8.1f}   unadapted {runs['unadapted'].get(k, float('nan')):8.1f}")
shared = set(runs["kshot N steps"])
for a, b in (("kshot N steps", "unadapted"), ("kshot N steps", "kshot 1 step"), ("kshot 1 step", "unadapted")):
    x = {k: v for k, v in runs[a].items() if k in shared}
    y = {k: v for k, v in runs[b].items() if k in shared}
    print(f"{a} − {b}: {difference(x, y).text(1)}")

"""k-shot (network steps, gains steps) against the unadapted prior, paired over the held-out
task x seed pairs of `diagnostics.adaptation closed-loop` runs on one CPU.

usage: pair.py GAINS.json NETWORK.json   (GAINS.json holds the unadapted trials too)
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.report.intervals import difference  # noqa: E402

gains, network = (json.load(open(p)) for p in sys.argv[1:3])
key = lambda r: (r["task"], r["seed"])  # noqa: E731
runs = {"k-shot, gains": {key(r): r for r in gains if r["variant"] == "kshot"},
        "unadapted": {key(r): r for r in gains if r["variant"] == "unadapted"},
        "k-shot, network": {key(r): r for r in network if r["variant"] == "kshot"}}
print("| task, seed | k-shot, network | k-shot, gains | unadapted |")
print("|---|---|---|---|")
for k in sorted(runs["unadapted"]):
    print(f"| {k[0]}, {k[1]} | " + " | ".join(f"{runs[n][k]['ret']:.1f} ({runs[n][k]['distance']:.2f} m)"
                                              for n in ("k-shot, network", "k-shot, gains", "unadapted")) + " |")
for n in runs:
    rets = [r["ret"] for r in runs[n].values()]
    print(f"{n}: mean return {sum(rets) / len(rets):.1f} over {len(rets)} trials")
for a, b in (("k-shot, network", "unadapted"), ("k-shot, gains", "unadapted"), ("k-shot, gains", "k-shot, network")):
    print(f"{a} − {b}: {difference({k: r['ret'] for k, r in runs[a].items()}, {k: r['ret'] for k, r in runs[b].items()}).text(1)}")

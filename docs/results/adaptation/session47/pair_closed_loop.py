"""k-shot − unadapted, paired over terrain x seed, for closed-loop JSON files (one per argument),
and each file's pairs against the first file's (the same tasks and seeds)."""
import json
import sys

import numpy as np

from mole_cli.report.intervals import bootstrap_mean


def pairs(path):
    rows = json.load(open(path))
    by = {(r["task"], r["seed"], r["variant"]): r for r in rows}
    keys = sorted({(t, s) for t, s, _ in by})
    return keys, {k: by[(*k, "kshot")]["ret"] - by[(*k, "unadapted")]["ret"] for k in keys}, by


first = None
for path in sys.argv[1:]:
    keys, diff, by = pairs(path)
    d = np.array([diff[k] for k in keys])
    print(f"{path}: k-shot − unadapted {bootstrap_mean(d).text()}; per pair {np.round(d).astype(int).tolist()}")
    for t in sorted({t for t, _ in keys}):
        print(f"  terrain {t}: {np.mean([diff[k] for k in keys if k[0] == t]):+.0f}")
    if first is None:
        first = by
        continue
    for variant in ("kshot", "unadapted"):
        both = [k for k in keys if (*k, variant) in first]
        e = np.array([by[(*k, variant)]["ret"] - first[(*k, variant)]["ret"] for k in both])
        print(f"  {variant} − first file's: {bootstrap_mean(e).text()}")

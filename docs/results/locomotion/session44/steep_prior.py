"""Terrain trials with priors meta-trained on steep ramps (``--train-set steep``) against the
shipped priors' trials (the paper's gentle ramps), same seeds, same CPU, same horizon.

Usage: PYTHONPATH=. python docs/results/locomotion/session44/steep_prior.py STEEP GENTLE

STEEP is the compare's results.parquet with the steep-trained prior and plain model, GENTLE the
published terrain rows (docs/results/paper/data/cheetah-slopes/results.parquet). Prints, per
schedule and method, each prior's return (upright share) and steep − gentle paired over seeds,
then how far the trials got: the terrain pieces start at 10 m, so a trial whose final x is
short of the first piece's end never crossed it.
"""

import sys

import pandas as pd

from mole_cli.report.claims import paired_rows

#: Where each schedule's first piece ends (m): basin and hill are 6 m long, steep rises over 18 m,
#: landscape's first steep section ends 27 m past its start.
FIRST_PIECE_END = {"basin": 16.0, "hill": 16.0, "steep": 28.0, "landscape": 37.0}

steep, gentle = (pd.read_parquet(p) for p in sys.argv[1:3])
gentle = gentle[gentle["seed"].isin(set(steep["seed"]))]
print("| schedule | method | gentle prior: return (upright) | steep prior: return (upright) | steep − gentle (95%, paired) |")
print("|---|---|---|---|---|")
print("\n".join(paired_rows(gentle, steep)))
print("\n| schedule | method | gentle: final x (m), mean / max | steep: final x (m), mean / max | steep: trials past the first piece |")
print("|---|---|---|---|---|")
for (schedule, method), s in steep.groupby(["schedule", "method"], sort=False):
    g = gentle[(gentle["schedule"] == schedule) & (gentle["method"] == method)]
    end = FIRST_PIECE_END.get(schedule, float("nan"))
    past = int((s["final_x"] > end).sum())
    print(f"| {schedule} | {method} | {g['final_x'].mean():.1f} / {g['final_x'].max():.1f} | "
          f"{s['final_x'].mean():.1f} / {s['final_x'].max():.1f} | {past} of {len(s)} |")

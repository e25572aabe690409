"""The terrain rows with heights above the ground (models retrained with ``--heights ground``)
against the published rows with world heights, same seeds, CPU kind, horizon and precision.

Usage: PYTHONPATH=. python docs/results/locomotion/session45/ground_vs_world.py GROUND WORLD

GROUND and WORLD are the two compares' results.parquet. Prints, per schedule and method, each
one's return (upright share) and ground − world paired over seeds, then how far the trials got
and how many crossed the first terrain piece (basin and hill end 16 m from the start, steep's
ramp at 28 m, landscape's first steep section at 37 m).
"""

import sys

import pandas as pd

from mole_cli.report.claims import paired_rows

PIECE_END = {"basin": 16.0, "hill": 16.0, "steep": 28.0, "landscape": 37.0}

ground, world = (pd.read_parquet(p) for p in sys.argv[1:3])
world = world[world["seed"].isin(set(ground["seed"]))]
print("| schedule | method | world heights: return (upright) | ground heights: return (upright) | ground − world (95%, paired) |")
print("|---|---|---|---|---|")
print("\n".join(paired_rows(world, ground)))
print("\n| schedule | method | world: final x (m), mean / max, past the first piece | ground: final x (m), mean / max, past the first piece |")
print("|---|---|---|---|")
for (schedule, method), g in ground.groupby(["schedule", "method"], sort=False):
    w = world[(world["schedule"] == schedule) & (world["method"] == method)]
    end = PIECE_END[schedule]
    cells = [f"{d['final_x'].mean():.1f} / {d['final_x'].max():.1f}, {int((d['final_x'] > end).sum())} of {len(d)}"
             for d in (w, g)]
    print(f"| {schedule} | {method} | {cells[0]} | {cells[1]} |")

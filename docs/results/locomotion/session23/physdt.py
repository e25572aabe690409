"""Crawler: does a finer MuJoCo timestep make the 100 Hz transition easier to learn?
physdt.py DT[,DT...] [transitions] [epochs]"""
import sys, json, time
import torch
import tasks.crawler as C
from mole_cli.diagnostics import locomotion as L

torch.set_num_threads(1)
dts = [float(x) for x in sys.argv[1].split(",")]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 9600
ep = int(sys.argv[3]) if len(sys.argv) > 3 else 30
for dt in dts:
    C.PHYSICS_DT = dt
    t0 = time.time()
    row = L.rate_study("crawler", "cripple", [0.01], n, ep, (256, 256, 256), 0)[0]
    row.update(physics_dt=dt, wall_s=round(time.time() - t0))
    print(json.dumps(row), flush=True)

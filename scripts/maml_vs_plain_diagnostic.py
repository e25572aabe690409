"""Issue-3 diagnostic on a paper meta-train run's data (iterations 0-3): plain vs MAML-from-plain.

Usage: python scripts/maml_vs_plain_diagnostic.py  (reads runs/paper/cheetah-malfunction)
"""
import time

import torch
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.maml import train_prior, adapted_loss
from mole_cli.learning.fit import train_supervised
torch.set_num_threads(1)
D = "/work/main/runs/paper/cheetah-malfunction"
n_it = 4
ref = load_model(D + "/checkpoints/iter00-prior.safetensors")[1]
cfg = ref.config
buf = RolloutBuffer.load(D + "/data/train-iter00.parquet")
for i in range(1, n_it): buf.extend(RolloutBuffer.load(D + f"/data/train-iter{i:02d}.parquet"))
val = RolloutBuffer.load(D + "/data/val-iter00.parquet")
for i in range(1, n_it): val.extend(RolloutBuffer.load(D + f"/data/val-iter{i:02d}.parquet"))
model = DynamicsModel(cfg, Normaliser.fit(buf.all_transitions(), cfg))
vt = val.sample_windows(1024, 16, 16, torch.Generator().manual_seed(1))
tr = buf.sample_windows(1024, 16, 16, torch.Generator().manual_seed(2))
print("train", len(buf.all_transitions()), "val transitions", len(val.all_transitions()), flush=True)
t0 = time.time()
def report(tag, p):
    print(tag, "val", [round(x, 4) for x in adapted_loss(model, p, vt, 16, 16)],
          "train", [round(x, 4) for x in adapted_loss(model, p, tr, 16, 16)], round(time.time() - t0), flush=True)
plain = init_params(cfg, torch.Generator().manual_seed(0))
for r in range(6):
    plain = train_supervised(model, plain, buf.all_transitions(), 10, 512, torch.Generator().manual_seed(r)).params
    report(f"plain epochs {10*(r+1)}", plain)
for name, start in (("maml-from-plain", plain), ("maml-scratch", init_params(cfg, torch.Generator().manual_seed(0)))):
    p = start
    for r in range(8):
        p = train_prior(model, p, buf.sample_windows, epochs=1, steps_per_epoch=250,
                        generator=torch.Generator().manual_seed(100 + r)).params
        report(f"{name} steps {250*(r+1)}", p)

"""MAML from the plain model's weights on a run's iteration-0 data, scored on the loop's own val windows.
usage: warm.py RUN EPOCHS INIT(plain|prior) [ETA]"""
import sys, time, json
import torch
from pathlib import Path as _P; sys.path.insert(0, str(_P(__file__).resolve().parents[4]))
from pathlib import Path
from mole_cli.io.checkpoint import load_model
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.maml import adapted_loss, steps_per_epoch, train_prior
from mole_cli.runtime import derive_seeds
torch.set_num_threads(1)
run, epochs, init = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
eta = float(sys.argv[4]) if len(sys.argv) > 4 else 0.1
k, m = 64, 16
train = RolloutBuffer.load(run / "data/train-iter00.parquet")
val = RolloutBuffer.load(run / "data/val-iter00.parquet")
plain, model, _ = load_model(run / "checkpoints/iter00-mbrl.safetensors")
prior, _, _ = load_model(run / "checkpoints/iter00-prior.safetensors")
val_gen = torch.Generator().manual_seed(derive_seeds(0, 1, stream=2000)[0])
val_tasks = val.sample_windows(256, k, m, val_gen)
for name, p in (("plain", plain), ("prior", prior)):
    print(name, "pre/post", adapted_loss(model, p, val_tasks, k, m, eta if name == "prior" else 0.01), flush=True)
n = steps_per_epoch(len(train), 16, k, m)
t0 = time.time()
start = plain if init == "plain" else prior
res = train_prior(model, start, train.sample_windows, epochs, n, torch.Generator().manual_seed(7), k=k, m=m,
                  meta_batch=16, inner_lr=eta, outer_lr=0.001, val_tasks=val_tasks,
                  callback=lambda log: print(f"epoch {log.epoch} pre {log.val_pre:.4f} post {log.val_loss:.4f} ({time.time()-t0:.0f} s)", flush=True))

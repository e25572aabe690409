"""H-step open-loop error on the crawler run's held-out rollouts, in common units (the target std of
the given reference model's normaliser), per horizon step, for several model files."""
import glob, json, sys
import torch
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model
torch.set_num_threads(1)
run = "runs/priors-full/crawler-cripple"; H = 10
val = RolloutBuffer.load(sorted(glob.glob(f"{run}/data/val-iter*.parquet"))[0])
for p in sorted(glob.glob(f"{run}/data/val-iter*.parquet"))[1:]: val.extend(RolloutBuffer.load(p))
S, A = [], []
for r in val.rollouts:
    for t in range(0, r.action.shape[0] - H + 1, 5): S.append(r.obs[t:t + H + 1]); A.append(r.action[t:t + H])
S, A = torch.stack(S), torch.stack(A)
_, ref, _ = load_model(sys.argv[1]); std = ref.normaliser.denormalise_target(torch.ones(S.shape[-1])) - ref.normaliser.denormalise_target(torch.zeros(S.shape[-1]))
for path in sys.argv[1:]:
    p, m, _ = load_model(path); s = S[:, 0]; errs = []
    with torch.no_grad():
        for h in range(H):
            s = m.predict(p, s, A[:, h]); errs.append(float(((s - S[:, h + 1]) / std).square().mean()))
    print(json.dumps(dict(model=path.split("/")[-1], h1=round(errs[0], 4), h5=round(errs[4], 4), h10=round(errs[9], 4))))

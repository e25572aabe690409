"""How much of the crawler's task-fit gain do several clipped SGD steps on K transitions recover?

On the held-out rollouts `diagnostics.ceiling --save-rollouts` kept (the 12 tasks x 300 steps of
`adaptation held-out`), the same 512 windows as `adaptation held-out` (K = 64, M = 16, seed 0):
the query loss of the prior and of the plain model after N SGD steps of step size η on the
window's support, each gradient clipped to norm 3 (the crawler's trial setting), over the plain
model's unadapted query loss.

usage: steps.py ROLLOUTS.parquet ENV FAMILY [K]
"""
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.io.checkpoint import load_model
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.functional import sgd_step
from mole_cli.learning.transitions import Transitions

STEPS = (1, 2, 3, 5, 10)
ETAS = (0.01, 0.03)
CLIP = 3.0


def main() -> None:
    torch.set_num_threads(1)
    buf = RolloutBuffer.load(sys.argv[1])
    env, family = sys.argv[2], sys.argv[3]
    k = int(sys.argv[4]) if len(sys.argv) > 4 else 64
    m = 16
    fam = ROOT / "mole_cli/priors" / f"{env}-{family}"
    prior, model, _ = load_model(fam / "prior.safetensors")
    plain, plain_model, _ = load_model(fam / "mbrl.safetensors")
    windows = buf.sample_windows(512, k, m, torch.Generator().manual_seed(0))
    models = {"plain": (plain_model, plain), "prior": (model, prior)}
    totals = {(name, eta, n): 0.0 for name in models for eta in ETAS for n in (0, *STEPS)}
    for w in range(windows.obs.shape[0]):
        sup = Transitions(windows.obs[w, :k], windows.action[w, :k], windows.next_obs[w, :k])
        qry = Transitions(windows.obs[w, k:], windows.action[w, k:], windows.next_obs[w, k:])
        for name, (mdl, params) in models.items():
            for eta in ETAS:
                p = params
                with torch.no_grad():
                    totals[name, eta, 0] += float(mdl.loss(p, qry))
                for n in range(1, max(STEPS) + 1):
                    p = sgd_step(mdl.loss, p, sup, eta, max_norm=CLIP)
                    if n in STEPS:
                        with torch.no_grad():
                            totals[name, eta, n] += float(mdl.loss(p, qry))
    base = totals["plain", ETAS[0], 0]
    print(f"{env}-{family}, K = {k}, M = {m}, 512 windows, clip {CLIP:g}; query loss / the plain model's unadapted")
    print("| model | η | " + " | ".join(f"{n} step{'s' if n > 1 else ''}" for n in (0, *STEPS)) + " |")
    print("|---|---|" + "---|" * (len(STEPS) + 1))
    for name in models:
        for eta in ETAS:
            print(f"| {name} | {eta:g} | " + " | ".join(f"{totals[name, eta, n] / base:.3f}" for n in (0, *STEPS)) + " |")
    print(f"plain model unadapted: {base / windows.obs.shape[0]:.4f}")


if __name__ == "__main__":
    main()

"""Where does k-shot's gain on the crawler come from: the task, or the query's own stretch of trajectory?

On the held-out rollouts `diagnostics.ceiling --again --save-rollouts` kept (12 tasks x 300 steps,
and a second rollout of each task from another start and policy seed), the same 512 windows as
`adaptation held-out` (K = 64, M = 16, seed 0). Each window's query is adapted to with N clipped
SGD steps (η = 0.01, norm 3, the crawler's trial setting) on one of three supports of K transitions:
  local   the K transitions just before the query (what k-shot uses);
  again   K consecutive transitions of the second rollout of the same task (random start);
  other   K consecutive transitions of the next task's first rollout (random start);
  last64  the 64 transitions just before the query (K > 64 only: K = 64's support on these queries).
KINDS (comma-separated) picks some of them.
Printed: query loss over the plain model's unadapted one.

usage: support.py ROLLOUTS.parquet AGAIN.parquet ENV FAMILY [K [KINDS]]
"""
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(ROOT))
from mole_cli.io.checkpoint import load_model
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.functional import sgd_step
from mole_cli.learning.transitions import Transitions

STEPS = (1, 3, 5, 10)
ETA, CLIP, M, N = 0.01, 3.0, 16, 512


def window(t: Transitions, start: int, length: int) -> Transitions:
    return Transitions(t.obs[start:start + length], t.action[start:start + length], t.next_obs[start:start + length])


def main() -> None:
    torch.set_num_threads(1)
    buf, again = RolloutBuffer.load(sys.argv[1]), RolloutBuffer.load(sys.argv[2])
    env, family = sys.argv[3], sys.argv[4]
    K = int(sys.argv[5]) if len(sys.argv) > 5 else 64
    fam = ROOT / "mole_cli/priors" / f"{env}-{family}"
    prior, model, _ = load_model(fam / "prior.safetensors")
    plain, plain_model, _ = load_model(fam / "mbrl.safetensors")
    firsts = [r.transitions() for r in buf.rollouts]
    seconds = [r.transitions() for r in again.rollouts]
    # The windows of RolloutBuffer.sample_windows(N, K, M, seed 0), with the rollout each lies in.
    windows = buf.sample_windows(N, K, M, torch.Generator().manual_seed(0))
    lengths = np.array([len(r) for r in buf.rollouts])
    starts_per = lengths - (K + M) + 1
    draw = torch.randint(int(starts_per.sum()), (N,), generator=torch.Generator().manual_seed(0)).numpy()
    cum = np.cumsum(starts_per)
    which = np.searchsorted(cum, draw, side="right")
    rng = np.random.default_rng(1)
    models = {"plain": (plain_model, plain), "prior": (model, prior)}
    kinds = tuple(sys.argv[6].split(",")) if len(sys.argv) > 6 else ("local", "again", "other") + (("last64",) if K > 64 else ())
    totals = {(name, kind, n): 0.0 for name in models for kind in kinds for n in (0, *STEPS)}
    for w in range(N):
        qry = Transitions(windows.obs[w, K:], windows.action[w, K:], windows.next_obs[w, K:])
        r = int(which[w])
        supports = {"local": Transitions(windows.obs[w, :K], windows.action[w, :K], windows.next_obs[w, :K]),
                    "again": window(seconds[r], int(rng.integers(len(seconds[r].obs) - K + 1)), K),
                    "other": window(firsts[(r + 1) % len(firsts)],
                                    int(rng.integers(len(firsts[(r + 1) % len(firsts)].obs) - K + 1)), K),
                    "last64": Transitions(windows.obs[w, K - 64:K], windows.action[w, K - 64:K],
                                          windows.next_obs[w, K - 64:K])}
        for name, (mdl, params) in models.items():
            with torch.no_grad():
                q0 = float(mdl.loss(params, qry))
            for kind in kinds:
                totals[name, kind, 0] += q0
                p = params
                for n in range(1, max(STEPS) + 1):
                    p = sgd_step(mdl.loss, p, supports[kind], ETA, max_norm=CLIP)
                    if n in STEPS:
                        with torch.no_grad():
                            totals[name, kind, n] += float(mdl.loss(p, qry))
    base = totals["plain", kinds[0], 0]
    print(f"{env}-{family}, K = {K}, M = {M}, {N} windows, η = {ETA:g}, clip {CLIP:g}; "
          "query loss / the plain model's unadapted")
    print("| model | support | " + " | ".join(f"{n} step{'s' if n != 1 else ''}" for n in (0, *STEPS)) + " |")
    print("|---|---|" + "---|" * (len(STEPS) + 1))
    for name in models:
        for kind in kinds:
            print(f"| {name} | {kind} | " + " | ".join(f"{totals[name, kind, n] / base:.3f}" for n in (0, *STEPS)) + " |")


if __name__ == "__main__":
    main()

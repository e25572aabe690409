"""CEM on alternate500 with another cheetah posture weight (module constant patched in-process)."""
import sys
from pathlib import Path
import tasks.cheetah as ch
from mole_cli.config import trial_config
from mole_cli.stages.trial import run_trial

weight, out = float(sys.argv[1]), Path(sys.argv[2])
ch.POSTURE_WEIGHT = weight
for spec in sys.argv[3:]:
    method, seed = spec.split(":")
    cfg = trial_config(env="cheetah", family="malfunction", schedule="alternate500", method=method, seed=int(seed),
                       preset="full", steps=2000, precision="bf16",
                       prior=str(Path("mole_cli/priors/cheetah-malfunction/prior.safetensors").resolve()),
                       plain=str(Path("mole_cli/priors/cheetah-malfunction/mbrl.safetensors").resolve()))
    r = run_trial(cfg, out / f"w{weight:g}-{method}-s{seed}", show_progress=False)
    print(method, seed, r, flush=True)

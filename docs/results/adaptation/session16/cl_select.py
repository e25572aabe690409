"""k-shot return of each checkpoint on held-out training-distribution tasks (exploration)."""
import json, sys, time
from pathlib import Path
import numpy as np
import tasks
from mole_cli.runtime import configure_cpu
configure_cpu()
from mole_cli.config import trial_config
from mole_cli.io.checkpoint import load_model
from mole_cli.stages.trial import resolve_trial, trial_steps
from mole_cli.diagnostics.adaptation import HELD_OUT_STREAM

env_name, family, run, its, n_tasks, steps, seeds, out = sys.argv[1:9]
spec = tasks.ENVS[env_name]; fam = spec.family(family)
for it in [int(x) for x in its.split(",")]:
    path = Path(run) / "checkpoints" / f"iter{it:02d}-prior.safetensors"
    params, model, _ = load_model(path, expect_env=env_name, expect_family=family)
    for i in range(int(n_tasks)):
        schedule = fam.sample_train(np.random.default_rng([HELD_OUT_STREAM, i]))
        for seed in range(int(seeds)):
            t0 = time.perf_counter()
            cfg = resolve_trial(trial_config(env=env_name, family=family, schedule=f"held-out-{i}", method="kshot",
                                             seed=seed, preset="default", steps=int(steps), precision="bf16",
                                             prior=str(path)))
            env = spec.make(family, schedule, max_steps=int(steps) + cfg.k)
            total, x0, x, up = 0.0, None, None, 0
            for rec in trial_steps(cfg, env, model, params):
                total += rec.reward; x0 = rec.x if x0 is None else x0; x = rec.x
            row = dict(iteration=it, task=i, seed=seed, ret=total, distance=x - x0, s=time.perf_counter() - t0)
            print(json.dumps(row), flush=True)
            with open(out, "a") as f: f.write(json.dumps(row) + "\n")

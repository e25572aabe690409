"""The bf16 plan with and without fp32 re-scoring, the weight binding, and the 16-row fp32 forward alone.

Usage: PYTHONPATH=. python docs/results/speed/session42/rescore.py
"""
import statistics
import time
from pathlib import Path

import torch

from mole_cli.planning.forward import PlanningForward
from mole_cli.planning.planner import PlannerConfig, make_planner
from mole_cli.runtime import configure_cpu
from mole_cli.stages.bench import _bench_setup

configure_cpu(2)
env, model, params, data, mt, tc = _bench_setup("paper", Path("mole_cli/priors/cheetah-malfunction/prior.safetensors"))
cmd = env.current_command(); rew = lambda o,a,nx: env.reward(o,a,nx,cmd)
obs = torch.as_tensor(data.obs[0]); fw = PlanningForward(model)
calls = {}
for r in (0, 16):
    pl = make_planner(PlannerConfig(1000, 10, "bf16", rescore=r), env.action_space.low, env.action_space.high, seed=0)
    calls[f"plan rescore={r}"] = lambda pl=pl: pl.plan(fw.bind(params, "bf16"), rew, obs, predict_fp32=fw.bind(params, "fp32"))
calls["bind bf16"] = lambda: fw.bind(params, "bf16")
calls["bind fp32"] = lambda: fw.bind(params, "fp32")
p32 = fw.bind(params, "fp32"); s16 = obs.expand(16, -1).contiguous(); a16 = torch.zeros(16, 6)
def fp32_16():
    with torch.inference_mode():
        s = s16
        for _ in range(10): s = p32(s, a16)
calls["fp32 forward 16 rows x 10"] = fp32_16
t = {k: [] for k in calls}
for f in calls.values(): f()
for _ in range(30):
    for k, f in calls.items():
        t0 = time.perf_counter(); f(); t[k].append(1e3*(time.perf_counter()-t0))
for k, v in t.items(): print(f"{k:28s} {statistics.median(v):.2f} ms")

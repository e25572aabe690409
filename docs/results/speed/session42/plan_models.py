"""The agent's bf16 plan with two priors and two reward callables, interleaved (20 plans each).

Usage: PYTHONPATH=. python docs/results/speed/session42/plan_models.py  (needs /tmp/mt/run from a 2-iteration meta-train)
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
setups = {}
for name, f in (("shipped", "mole_cli/priors/cheetah-malfunction/prior.safetensors"), ("2iter", "/tmp/mt/run/prior.safetensors")):
    env, model, params, data, mt, tc = _bench_setup("paper", Path(f))
    cmd = env.current_command()
    fw = PlanningForward(model)
    pl = make_planner(PlannerConfig(1000, 10, "bf16"), env.action_space.low, env.action_space.high, seed=0)
    score = env.score_fn("paper")
    obs = torch.as_tensor(data.obs[0])
    def plan(fw=fw, pl=pl, params=params, obs=obs, env=env, cmd=cmd):
        pl.plan(fw.bind(params, "bf16"), lambda o,a,nx: env.reward(o,a,nx,cmd), obs, predict_fp32=fw.bind(params, "fp32"))
    def plan_score(fw=fw, pl=pl, params=params, obs=obs, score=score):
        pl.plan(fw.bind(params, "bf16"), score, obs, predict_fp32=fw.bind(params, "fp32"))
    setups[name+" reward"] = plan; setups[name+" score_fn"] = plan_score
    print(name, model.config, {k: (v.dtype, v.is_contiguous()) for k, v in list(params.items())[:2]})
times = {k: [] for k in setups}
for f in setups.values(): f()
for _ in range(20):
    for k, f in setups.items():
        t0 = time.perf_counter(); f(); times[k].append(1e3*(time.perf_counter()-t0))
for k, v in times.items(): print(k, round(statistics.median(v), 2))

"""Thread scaling of the meta-train work: bf16 plan, MAML meta-step, plain minibatch step, at 1 and 2 torch threads."""
import statistics, time
from pathlib import Path
import torch
from mole_cli.planning.forward import PlanningForward
from mole_cli.planning.planner import PlannerConfig, make_planner
from mole_cli.runtime import configure_cpu
from mole_cli.stages.bench import _bench_setup
from mole_cli.learning.maml import make_optimizer, meta_step

configure_cpu(2)
env, model, params, data, mt, tc = _bench_setup("paper", Path("mole_cli/priors/cheetah-malfunction/prior.safetensors"))
cmd = env.current_command()
fw = PlanningForward(model)
pl = make_planner(PlannerConfig(1000, 10, "bf16"), env.action_space.low, env.action_space.high, seed=0)
obs = torch.as_tensor(data.obs[0])
def plan():
    pl.plan(fw.bind(params, "bf16"), lambda o,a,nx: env.reward(o,a,nx,cmd), obs, predict_fp32=fw.bind(params, "fp32"))
gen = torch.Generator().manual_seed(3)
starts = torch.randint(0, len(data) - mt.k - mt.m, (mt.meta_batch,), generator=gen)
idx = starts[:, None] + torch.arange(mt.k + mt.m)
tb = data[idx]
theta = {k: v.clone() for k, v in params.items()}
opt = make_optimizer(theta, mt.outer_lr)
def meta():
    meta_step(model, theta, opt, tb, mt.k, mt.m, mt.inner_lr, False, True, True)
th2 = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
opt2 = torch.optim.Adam(list(th2.values()), lr=1e-3)
bidx = torch.randint(0, len(data), (mt.batch_size,), generator=gen)
batch = data[bidx]
def plain():
    opt2.zero_grad(); loss = model.loss(th2, batch) if hasattr(model, "loss") else None
    loss.backward(); opt2.step()
print("meta_batch", mt.meta_batch, "batch", mt.batch_size, "k m", mt.k, mt.m)
fns = {"plan": plan, "meta": meta, "plain": plain}
times = {(k, t): [] for k in fns for t in (1, 2)}
for f in fns.values(): f()
for r in range(15):
    for t in ((1, 2) if r % 2 == 0 else (2, 1)):
        torch.set_num_threads(t)
        for k, f in fns.items():
            t0 = time.perf_counter(); f(); times[(k, t)].append(1e3 * (time.perf_counter() - t0))
for k in fns:
    a, b = statistics.median(times[(k, 1)]), statistics.median(times[(k, 2)])
    print(f"{k}: 1 thread {a:.2f} ms, 2 threads {b:.2f} ms, speed-up {a/b:.2f}")

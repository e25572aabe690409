import time, sys, cProfile, pstats, torch, numpy as np
import tasks
from mole_cli.runtime import configure_cpu
from mole_cli.stages.models import model_config_for
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.learning.maml import train_prior, steps_per_epoch, adapted_loss
from mole_cli.learning.fit import train_supervised
configure_cpu(); torch.set_num_threads(2)
env = tasks.ENVS["cheetah"].make("malfunction")
mcfg = model_config_for(env, (500,500,500))
rng = np.random.default_rng(0)
def buf(n_roll, T=150):
    b = RolloutBuffer(mcfg.obs_dim, mcfg.action_dim)
    for r in range(n_roll):
        obs = rng.standard_normal((T+1, mcfg.obs_dim)).astype(np.float32)
        act = rng.uniform(-1,1,(T, mcfg.action_dim)).astype(np.float32)
        b.add(obs, act, "t")
    return b
tb, vb = buf(int(sys.argv[1]) if len(sys.argv)>1 else 200), buf(24)
model = DynamicsModel(mcfg, Normaliser.fit(tb.all_transitions(), mcfg))
gen = torch.Generator().manual_seed(0)
params = init_params(mcfg, gen, "cpu")
val_tasks = vb.sample_windows(256, 16, 16, gen)
n_steps = steps_per_epoch(len(tb), 16, 16, 16)
print("data", len(tb), "meta steps/epoch", n_steps)
what = sys.argv[2] if len(sys.argv)>2 else "both"
def run_prior(ep):
    return train_prior(model, params, tb.sample_windows, ep, n_steps, gen, val_tasks=val_tasks)
def run_plain(ep):
    return train_supervised(model, params, tb.all_transitions(), ep, 512, gen, val=vb.all_transitions())
run_prior(1); run_plain(1)
for f in (run_prior, run_plain, run_prior, run_plain):
    t=time.perf_counter(); f(2); print(f.__name__, "2 epochs", round(time.perf_counter()-t,3))
t=time.perf_counter()
for _ in range(5): adapted_loss(model, params, val_tasks, 16, 16, 0.01)
print("adapted_loss val", (time.perf_counter()-t)/5)
if len(sys.argv)>3:
  pr = cProfile.Profile(); pr.enable()
  run_prior(2); run_plain(2); pr.disable()
  pstats.Stats(pr).sort_stats("tottime").print_stats(25)

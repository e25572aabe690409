"""Crawler closed loop, plain 3x500 model on random-action data, per MuJoCo timestep.
clp.py DT[,DT...] ROLLOUTS EPOCHS STEPS SEEDS"""
import sys, json, time
from dataclasses import asdict
import torch
import tasks
import tasks.crawler as C
from mole_cli.diagnostics import locomotion as L
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.stages.models import model_config_for
from mole_cli.stages.rollouts import collect
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config

torch.set_num_threads(1)
dts = [float(x) for x in sys.argv[1].split(",")]
n_roll, epochs, steps, seeds = (int(x) for x in sys.argv[2:6])
for dt in dts:
    C.PHYSICS_DT = dt
    t0 = time.time()
    env = tasks.ENVS["crawler"].make("cripple")
    train, _ = collect(env, n_roll, 300, 0, stream=0, label="train")
    val, _ = collect(env, max(1, n_roll // 8), 300, 0, stream=1, label="val")
    mcfg = model_config_for(env, (500, 500, 500))
    data = train.all_transitions()
    model = DynamicsModel(mcfg, Normaliser.fit(data, mcfg))
    gen = torch.Generator().manual_seed(0)
    res = train_supervised(model, init_params(mcfg, gen), data, epochs, 512, gen, val=val.all_transitions(), select="best-val")
    params = res.params
    with torch.no_grad():
        vm = float(model.loss(params, val.all_transitions()))
    torch.save(dict(params=params), f"/work/exp/s23/clp-model-{dt}.pt")
    rho = L.ranking_correlation(env, model, params, seed=0)
    out = dict(physics_dt=dt, transitions=len(data), val_mse=vm, spearman_random=rho, train_s=round(time.time() - t0))
    print(json.dumps(out), flush=True)
    for seed in range(seeds):
        e = tasks.ENVS["crawler"].make("cripple", "normal", max_steps=steps)
        agent = make_agent(model, params, "mbrl", e.action_space.low, e.action_space.high, seed=seed,
                           planner=planner_config("cem", precision="fp32"))
        st = L.run_episode(e, lambda o: agent.act(o, e.score_fn("shaped")).action, steps, seed, f"clp{dt}")
        print(json.dumps(dict(physics_dt=dt, **asdict(st))), flush=True)

"""Crawler MBRL loop (plain model only) with the gait planner: random data, then on-policy rounds.
gaitloop.py NAME H N ROUNDS ROLLOUTS_PER_ROUND EVAL_STEPS"""
import sys, json, time
from dataclasses import asdict
import torch
import tasks
from mole_cli.diagnostics import locomotion as L
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.stages.models import model_config_for
from mole_cli.stages.rollouts import collect, AgentPolicy
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config

torch.set_num_threads(1)
name, H, N, rounds, per_round, eval_steps = sys.argv[1], *(int(x) for x in sys.argv[2:7])
pc = planner_config("gait", horizon=H, n_candidates=N)
env = tasks.ENVS["crawler"].make("cripple")
train, _ = collect(env, 288, 300, 0, stream=0, label="rand")
val, _ = collect(env, 16, 300, 0, stream=1, label="vrand")
mcfg = model_config_for(env, (500, 500, 500))
data = train.all_transitions()
model = DynamicsModel(mcfg, Normaliser.fit(data, mcfg))
gen = torch.Generator().manual_seed(0)
params = train_supervised(model, init_params(mcfg, gen), data, 20, 512, gen, val=val.all_transitions(), select="best-val").params

def evaluate(tag, seed=0):
    e = tasks.ENVS["crawler"].make("cripple", "normal", max_steps=eval_steps)
    agent = make_agent(model, params, "mbrl", e.action_space.low, e.action_space.high, seed=seed, planner=pc,
                       family=e.action_family())
    st = L.run_episode(e, lambda o: agent.act(o, e.score_fn("shaped")).action, eval_steps, seed, tag)
    print(json.dumps(dict(name=name, tag=tag, **asdict(st))), flush=True)

evaluate("round0")
seeds = iter(range(10_000, 20_000))
for r in range(1, rounds + 1):
    t0 = time.time()
    def make_policy():
        agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=next(seeds),
                           planner=pc, family=env.action_family())
        return AgentPolicy(agent, "shaped"), agent.observe
    new, rets = collect(env, per_round, 300, r, stream=100 + r, make_policy=make_policy, label=f"round{r}")
    nv, _ = collect(env, 1, 300, r, stream=200 + r, make_policy=make_policy, label=f"vround{r}")
    with torch.no_grad():
        pre = float(model.loss(params, new.all_transitions()))
    train.extend(new); val.extend(nv)
    params = train_supervised(model, params, train.all_transitions(), 5, 512, gen, val=val.all_transitions(), select="best-val").params
    with torch.no_grad():
        post = float(model.loss(params, new.all_transitions()))
    print(json.dumps(dict(name=name, round=r, returns=[round(x, 1) for x in rets], new_mse_before=pre, new_mse_after=post,
                          transitions=len(train.all_transitions()), s=round(time.time() - t0))), flush=True)
torch.save(dict(params=params), f"/work/exp/s24/loop-{name}.pt")
evaluate(f"round{rounds}")
evaluate(f"round{rounds}", seed=1)

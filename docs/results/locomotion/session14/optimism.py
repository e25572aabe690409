"""Crawler: is the learned model's plan overrated by the model (the planner exploiting its errors)?
At states of the shipped planner's own rollouts (training tasks), the planner score (shaped, summed
over H) of: the model's CEM plan (model's estimate, truth), the true-simulator CEM plan (truth, the
model's estimate), 256 random sequences (truth: mean, max; model: max)."""
import json, sys
import numpy as np, torch, mujoco
import tasks
from mole_cli.diagnostics import locomotion as L
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
torch.set_num_threads(1)
model_path, n = sys.argv[1], int(sys.argv[2]); ENV, FAM, SHIP = (sys.argv[3:6] if len(sys.argv) > 3 else ("crawler", "cripple", "mole_cli/priors/crawler-cripple/mbrl.safetensors"))
env = tasks.ENVS[ENV].make(FAM, "normal", max_steps=2000)
params, model, _ = load_model(model_path)
shipped = load_model(SHIP)
walker = make_agent(shipped[1], shipped[0], "mbrl", env.action_space.low, env.action_space.high, seed=0,
                    planner=planner_config("cem", precision="bf16"))
agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=3,
                   planner=planner_config("cem"))
pol = lambda o: walker.act(o, env.score_fn("shaped")).action
oracle = L.OraclePlanner(env, planner_config("cem"), 5, "shaped")
score = env.score_fn("shaped")
fwd = agent.forward.bind(params, "fp32")
def model_score(obs, seqs):  # seqs (N, H, A) -> (N,)
    with torch.no_grad():
        s = torch.as_tensor(obs, dtype=torch.float32).expand(len(seqs), -1).clone(); tot = torch.zeros(len(seqs))
        a = torch.as_tensor(seqs, dtype=torch.float32)
        for h in range(a.shape[1]):
            nxt = fwd(s, a[:, h]); tot += score(s, a[:, h], nxt); s = nxt
    return tot.numpy()
rng = np.random.default_rng(7); rows = []
for state, obs, task in L.held_out_states(env, n, 0, policy=pol, rollout_steps=200):
    env.apply_task(task)
    oracle._state[:] = state
    true = lambda seqs: oracle._evaluate(obs, torch.as_tensor(seqs, dtype=torch.float32).permute(1, 0, 2)).numpy()
    mp = agent.planner.plan(fwd, score, torch.as_tensor(obs, dtype=torch.float32)).sequence.numpy()[None]
    op = oracle.planner.plan_with(lambda acts: oracle._evaluate(obs, acts)).sequence.numpy()[None]
    rnd = rng.uniform(-1, 1, (256,) + mp.shape[1:])
    tr, mr = true(rnd), model_score(obs, rnd)
    row = dict(model_plan_model=float(model_score(obs, mp)[0]), model_plan_true=float(true(mp)[0]),
               oracle_plan_true=float(true(op)[0]), oracle_plan_model=float(model_score(obs, op)[0]),
               random_true_mean=float(tr.mean()), random_true_max=float(tr.max()), random_model_mean=float(mr.mean()),
               random_model_max=float(mr.max()), true_of_model_best_random=float(tr[mr.argmax()]))
    rows.append(row); print(json.dumps({k: round(v, 3) for k, v in row.items()}), flush=True)
print("MEAN", json.dumps({k: round(float(np.mean([r[k] for r in rows])), 3) for k in rows[0]}))

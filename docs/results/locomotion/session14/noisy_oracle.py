"""Crawler: does planning fail because of the model's error *size* (noise) or its *structure*?
A: on the model's own planner states, per state: std of true H-step progress over 256 random
   sequences, std of (model - true), Spearman.  B: the true-simulator CEM with iid Gaussian noise
   of the measured residual size added to each candidate's progress, closed loop."""
import json, math, sys, time
import numpy as np, torch, mujoco
from mujoco import rollout
import tasks
from mole_cli.diagnostics import locomotion as L
from mole_cli.io.checkpoint import load_model
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config

torch.set_num_threads(1)
what = sys.argv[1]
MODEL = "mole_cli/priors/crawler-cripple/mbrl.safetensors"
env = tasks.ENVS["crawler"].make("cripple", "normal", max_steps=2000)
dt = env.control_dt
if what == "A":
    params, model, meta = load_model(MODEL)
    agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                       planner=planner_config("cem", precision="bf16"))
    pol = lambda o: agent.act(o, env.score_fn("shaped")).action
    rng = np.random.default_rng(1)
    m, fs, H = env.model, env.frame_skip, 10
    scratch = [mujoco.MjData(m)]
    rows = []
    for state, obs, task in L.held_out_states(env, int(sys.argv[2]), 0, policy=pol, rollout_steps=200):
        env.apply_task(task)
        heading = float(task.command.get("heading", 0.0))
        acts = rng.uniform(env.action_space.low, env.action_space.high, (256, H, env.action_space.shape[0]))
        ctrl = np.repeat(env.ctrl(acts), fs, axis=1); ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        st, se = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv; last = H * fs - 1
        fin = env.observe_states(st[:, last, 1:1 + nq], st[:, last, 1 + nq:1 + nq + nv], se[:, H * fs])
        d = np.array([math.cos(heading), math.sin(heading)])
        true = (L._com_xy(env, fin) - L._com_xy(env, obs)) @ d
        with torch.no_grad():
            s = torch.as_tensor(obs, dtype=torch.float32).expand(256, -1); a = torch.as_tensor(acts, dtype=torch.float32)
            for h in range(H): s = model.predict(params, s, a[:, h])
        pred = (L._com_xy(env, s.double().numpy()) - L._com_xy(env, obs)) @ d
        r = pred - true
        rows.append(dict(true_std=true.std(), res_std=r.std(), res_mean=r.mean(), rho=L._spearman(pred, true),
                         pearson=float(np.corrcoef(pred, true)[0, 1])))
        print(json.dumps({k: round(float(v), 5) for k, v in rows[-1].items()}), flush=True)
    print("MEAN", json.dumps({k: round(float(np.mean([x[k] for x in rows])), 5) for k in rows[0]}))
else:
    sigma_m = float(sys.argv[2]); steps = int(sys.argv[3]); seed = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    cfg = planner_config("cem")
    class Noisy(L.OraclePlanner):
        def __init__(s, *a, **k):
            super().__init__(*a, **k); s.rng = torch.Generator().manual_seed(1234 + seed)
        def _evaluate(s, obs, actions):
            sc = super()._evaluate(obs, actions)
            return sc + torch.randn(sc.shape, generator=s.rng) * (sigma_m / dt)
    t0 = time.time()
    st = L.run_episode(env, Noisy(env, cfg, seed, "shaped"), steps, seed, f"oracle+noise{sigma_m}")
    print(json.dumps({**st.__dict__, "sigma_m": sigma_m}), flush=True)

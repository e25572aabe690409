"""Signal vs error of H-step progress at random-action and own-planner states (shipped plain model)."""
import json, math, sys, time
import numpy as np, torch, mujoco
from mujoco import rollout
import tasks
from mole_cli.io.checkpoint import load_model
from mole_cli.diagnostics.locomotion import held_out_states, _com_xy, _spearman
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER
torch.set_num_threads(1)
env_name, family, model_path, out = sys.argv[1:5]
params, model, _ = load_model(model_path)
env = tasks.ENVS[env_name].make(family)
agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                   planner=planner_config(DEFAULT_PLANNER, precision="bf16"))
res = []
for kind, policy in (("random", None), ("mpc", lambda o: agent.act(o, env.score_fn()).action)):
    states = held_out_states(env, 16, 0, policy=policy)
    rng = np.random.default_rng(1)
    for H in (10, 20, 40):
        cs, st, se, sp, bias = [], [], [], [], []
        for state, obs, task in states:
            env.apply_task(task)
            heading = float(task.command.get("heading", 0.0)); d = np.array([math.cos(heading), math.sin(heading)])
            m, fs = env.model, env.frame_skip
            actions = rng.uniform(env.action_space.low, env.action_space.high, (256, H, env.action_space.shape[0]))
            ctrl = np.repeat(env.ctrl(actions), fs, axis=1); ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
            S, sens = rollout.rollout(m, [mujoco.MjData(m)], state[None], ctrl)
            last = H * fs - 1
            final = env.observe_states(S[:, last, 1:1 + m.nq], S[:, last, 1 + m.nq:1 + m.nq + m.nv], sens[:, H * fs])
            true = (_com_xy(env, final) - _com_xy(env, obs)) @ d
            with torch.no_grad():
                s = torch.as_tensor(obs, dtype=torch.float32).expand(256, -1); a = torch.as_tensor(actions, dtype=torch.float32)
                for h in range(H): s = model.predict(params, s, a[:, h])
            pred = (_com_xy(env, s.double().numpy()) - _com_xy(env, obs)) @ d
            cs.append(_spearman(pred, true)); st.append(true.std()); sp.append(pred.std())
            err = pred - true; se.append((err - err.mean()).std()); bias.append(err.mean())
        row = dict(states=kind, H=H, spearman=float(np.nanmean(cs)), true_std=float(np.mean(st)), pred_std=float(np.mean(sp)),
                   err_std=float(np.mean(se)), abs_bias=float(np.mean(np.abs(bias))))
        res.append(row); print(json.dumps(row), flush=True)
json.dump(res, open(out, "w"), indent=1)

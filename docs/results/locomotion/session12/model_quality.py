"""Exploration: which plain-model recipe ranks action sequences (10-step progress) best,
on random-action states and on states the shipped plain model's own planner visits."""
import glob, json, math, sys, time
import numpy as np, torch
import tasks
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params, mlp
from mole_cli.learning.fit import train_supervised
from mole_cli.learning.transitions import Transitions
from mole_cli.diagnostics.locomotion import held_out_states, _com_xy, _spearman
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER
import mujoco
from mujoco import rollout

env_name, family, run = sys.argv[1], sys.argv[2], sys.argv[3]
out = sys.argv[4]
torch.set_num_threads(1)
H = 10
def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
train, val = load("train"), load("val")
print("data", len(train), len(val), flush=True)
shipped_params, shipped_model, _ = load_model(f"{run}/mbrl.safetensors")
mcfg = shipped_model.config
model = DynamicsModel(mcfg, Normaliser.fit(train.all_transitions(), mcfg))

def windows(buf, h):
    obs, act = [], []
    for r in buf.rollouts:
        T = len(r)
        if T < h: continue
        o = r.obs.unfold(0, h + 1, 1).permute(0, 2, 1)  # (T-h+1, h+1, S)
        a = r.action.unfold(0, h, 1).permute(0, 2, 1)
        obs.append(o); act.append(a)
    return torch.cat(obs), torch.cat(act)

def multistep_loss(m, params, obs_w, act_w):
    s = obs_w[:, 0]
    std = m.normaliser.out_std if hasattr(m.normaliser, "out_std") else None
    tot = 0.0
    for h in range(act_w.shape[1]):
        s = m.predict(params, s, act_w[:, h])
        err = m.normaliser.normalise_target(s - obs_w[:, h + 1]) - m.normaliser.normalise_target(torch.zeros_like(s[:1]))
        tot = tot + err.square().mean()
    return tot / act_w.shape[1]

def train_multistep(m, params, epochs, gen, h=H, bs=256, lr=1e-4):
    ow, aw = windows(train, h)
    theta = {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
    opt = torch.optim.Adam(list(theta.values()), lr=lr)
    n = ow.shape[0]
    for e in range(epochs):
        order = torch.randperm(n, generator=gen)
        tot = 0.0
        for st in range(0, n, bs):
            idx = order[st:st + bs]
            loss = multistep_loss(m, theta, ow[idx], aw[idx])
            opt.zero_grad(); loss.backward(); opt.step(); tot += float(loss) * len(idx)
        print(f"  multistep epoch {e+1}: {tot/n:.4f}", flush=True)
    return {k: v.detach() for k, v in theta.items()}

def fit(seed, epochs):
    gen = torch.Generator().manual_seed(seed)
    return train_supervised(model, init_params(mcfg, gen), train.all_transitions(), epochs, 512, gen,
                            val=val.all_transitions()).params

env = tasks.ENVS[env_name].make(family)
# fixed evaluation sets: states + action sequences + true progress
def eval_set(policy, seed):
    rng = np.random.default_rng(seed + 1)
    m, fs = env.model, env.frame_skip
    scratch = [mujoco.MjData(m)]
    items = []
    for state, obs, task in held_out_states(env, 24, seed, policy=policy):
        env.apply_task(task)
        heading = float(task.command.get("heading", 0.0))
        actions = rng.uniform(env.action_space.low, env.action_space.high, (256, H, env.action_space.shape[0]))
        ctrl = np.repeat(env.ctrl(actions), fs, axis=1)
        ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        states, sensors = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv
        last = H * fs - 1
        final = env.observe_states(states[:, last, 1:1 + nq], states[:, last, 1 + nq:1 + nq + nv], sensors[:, H * fs])
        d = np.array([math.cos(heading), math.sin(heading)])
        true = (_com_xy(env, final) - _com_xy(env, obs)) @ d
        items.append((obs, actions, true, d))
    return items

def rank(models, items):
    cs = []
    for obs, actions, true, d in items:
        with torch.no_grad():
            preds = []
            for m, p in models:
                s = torch.as_tensor(obs, dtype=torch.float32).expand(256, -1)
                a = torch.as_tensor(actions, dtype=torch.float32)
                for h in range(H):
                    s = m.predict(p, s, a[:, h])
                preds.append((_com_xy(env, s.double().numpy()) - _com_xy(env, obs)) @ d)
            pred = np.mean(preds, axis=0)
        cs.append(_spearman(pred, true))
    return float(np.nanmean(cs))

t0 = time.time()
rand_items = eval_set(None, 0)
agent = make_agent(shipped_model, shipped_params, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                   planner=planner_config(DEFAULT_PLANNER, precision="bf16"))
mpc_items = eval_set(lambda o: agent.act(o, env.score_fn()).action, 0)
print(f"eval sets {time.time()-t0:.0f} s", flush=True)
ow_val, aw_val = windows(val, H)
results = []
def report(name, models, secs):
    with torch.no_grad():
        one = float(np.mean([float(m.loss(p, val.all_transitions())) for m, p in models]))
        ms = float(np.mean([float(multistep_loss(m, p, ow_val, aw_val)) for m, p in models]))
    row = dict(variant=name, val_1step=one, val_10step=ms, spearman_random=rank(models, rand_items),
               spearman_mpc=rank(models, mpc_items), train_s=secs)
    results.append(row); print(json.dumps(row), flush=True)
    json.dump(results, open(out, "w"), indent=1)

report("shipped", [(shipped_model, shipped_params)], 0)
t = time.time(); p0 = fit(0, 60); report("scratch-60ep", [(model, p0)], time.time() - t)
t = time.time(); pm = train_multistep(model, p0, 8, torch.Generator().manual_seed(5)); report("scratch+multistep8", [(model, pm)], time.time() - t)
t = time.time(); ens = [p0] + [fit(s, 60) for s in (1, 2, 3, 4)]; report("ensemble5", [(model, p) for p in ens], time.time() - t)

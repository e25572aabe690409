"""Exploration: does a yaw-invariant crawler model predict progress better?  Inputs: the 50-column
observation without anything that depends on the heading (positions, quaternion, yaw, world-frame
planar velocities), with the centre-of-mass velocity rotated into the heading frame; outputs: the
change of those features, the centre of mass's planar displacement in the heading frame and the
change of yaw.  Compared with the standard 3x500 plain model on the same data (best-val epochs)."""
import glob, json, math, sys, time
import numpy as np, torch
import mujoco
from mujoco import rollout
import tasks
from tasks.crawler import OBS_NAMES, JOINT_NAMES
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.io.checkpoint import load_model
from mole_cli.diagnostics.locomotion import held_out_states, _spearman
from mole_cli.planning.agent import make_agent
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER

run, base_model, out = sys.argv[1:4]
torch.set_num_threads(1)
H = 10
I = {n: i for i, n in enumerate(OBS_NAMES)}
INV = [I[n] for n in ["root_z", *[f"{j}_pos" for j in JOINT_NAMES], "root_wx", "root_wy", "root_wz",
                      *[f"{j}_vel" for j in JOINT_NAMES], "com_z", "com_vz", "root_vz", "up_z", "forward_z",
                      "left_z", "vel_forward", "vel_left"]]

def features(o):
    s, c = o[..., I["yaw_sin"]], o[..., I["yaw_cos"]]
    vx, vy = o[..., I["com_vx"]], o[..., I["com_vy"]]
    return torch.cat([o[..., INV], (c * vx + s * vy)[..., None], (-s * vx + c * vy)[..., None]], -1)

def yaw(o):
    return torch.atan2(o[..., I["yaw_sin"]], o[..., I["yaw_cos"]])

def targets(o, n):
    s, c = o[..., I["yaw_sin"]], o[..., I["yaw_cos"]]
    dx, dy = n[..., I["com_x"]] - o[..., I["com_x"]], n[..., I["com_y"]] - o[..., I["com_y"]]
    dyaw = torch.atan2(torch.sin(yaw(n) - yaw(o)), torch.cos(yaw(n) - yaw(o)))
    return torch.cat([features(n) - features(o), (c * dx + s * dy)[..., None], (-s * dx + c * dy)[..., None],
                      dyaw[..., None]], -1)

def load(kind):
    bufs = [RolloutBuffer.load(p) for p in sorted(glob.glob(f"{run}/data/{kind}-iter*.parquet"))]
    b = bufs[0]
    for o in bufs[1:]: b.extend(o)
    return b
train, val = load("train").all_transitions(), load("val").all_transitions()
f = lambda T: (torch.cat([features(T.obs), T.action], -1).float(), targets(T.obs, T.next_obs).float())
xtr, ytr = f(train); xva, yva = f(val)
xm, xs = xtr.mean(0), xtr.std(0) + 1e-8
ym, ys = ytr.mean(0), ytr.std(0) + 1e-8
gen = torch.Generator().manual_seed(0)
torch.manual_seed(0)  # exploration script only: the net's init
net = torch.nn.Sequential(torch.nn.Linear(xtr.shape[1], 500), torch.nn.ReLU(), torch.nn.Linear(500, 500), torch.nn.ReLU(),
                          torch.nn.Linear(500, 500), torch.nn.ReLU(), torch.nn.Linear(500, ytr.shape[1]))
opt = torch.optim.Adam(net.parameters(), lr=1e-3)
lossf = lambda x, y: ((net((x - xm) / xs) - (y - ym) / ys) ** 2).mean()
best = (float("inf"), 0, None)
t = time.time()
for ep in range(40):
    order = torch.randperm(len(xtr), generator=gen)
    for st in range(0, len(xtr), 512):
        i = order[st:st + 512]
        l = lossf(xtr[i], ytr[i]); opt.zero_grad(); l.backward(); opt.step()
    with torch.no_grad():
        v = float(lossf(xva, yva))
    if v < best[0]:
        best = (v, ep + 1, {k: p.clone() for k, p in net.state_dict().items()})
net.load_state_dict(best[2])
print(f"invariant model: best held-out {best[0]:.4f} at epoch {best[1]} ({time.time()-t:.0f} s)", flush=True)

params, model, _ = load_model(base_model)

def predict_inv(o, a):  # o (N, 50) start, a (N, H, 12) -> predicted planar displacement (N, 2) world
    feat, th = features(o).float(), yaw(o).float()
    pos = torch.zeros(o.shape[0], 2)
    with torch.no_grad():
        for h in range(a.shape[1]):
            y = net((torch.cat([feat, a[:, h]], -1) - xm) / xs) * ys + ym
            nf = len(INV) + 2
            feat = feat + y[:, :nf]
            c, s = torch.cos(th), torch.sin(th)
            pos = pos + torch.stack([c * y[:, nf] - s * y[:, nf + 1], s * y[:, nf] + c * y[:, nf + 1]], -1)
            th = th + y[:, nf + 2]
    return pos

def predict_base(o, a):
    s = o.float()
    with torch.no_grad():
        for h in range(a.shape[1]):
            s = model.predict(params, s, a[:, h])
    return torch.stack([s[:, I["com_x"]] - o[:, I["com_x"]], s[:, I["com_y"]] - o[:, I["com_y"]]], -1)

# 10-step progress on held-out rollouts, with the data's actions
vb = load("val")
starts, acts, true = [], [], []
for r in vb.rollouts:
    for t0 in range(0, len(r) - H, 5):
        starts.append(r.obs[t0]); acts.append(r.action[t0:t0 + H]); true.append(r.obs[t0 + H, I["com_x"]] - r.obs[t0, I["com_x"]])
S, A, Y = torch.stack(starts).double(), torch.stack(acts).float(), torch.stack(true).double()
rows = []
for name, fn in (("standard", predict_base), ("yaw-invariant", predict_inv)):
    p = fn(S, A)[:, 0].double()
    rows.append(dict(model=name, heldout_10step_progress_rmse_mm=float(((p - Y) ** 2).mean().sqrt() * 1000),
                     true_std_mm=float(Y.std() * 1000), spearman_windows=_spearman(p.numpy(), Y.numpy())))
print(rows, flush=True)

env = tasks.ENVS["crawler"].make("cripple")
def eval_set(policy, seed):
    rng = np.random.default_rng(seed + 1)
    m, fs = env.model, env.frame_skip
    scratch = [mujoco.MjData(m)]
    items = []
    for state, obs, task in held_out_states(env, 24, seed, policy=policy):
        env.apply_task(task)
        actions = rng.uniform(env.action_space.low, env.action_space.high, (256, H, env.action_space.shape[0]))
        ctrl = np.repeat(env.ctrl(actions), fs, axis=1)
        ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        states, sensors = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv
        last = H * fs - 1
        final = env.observe_states(states[:, last, 1:1 + nq], states[:, last, 1 + nq:1 + nq + nv], sensors[:, H * fs])
        true = final[:, I["com_x"]] - obs[I["com_x"]]
        items.append((obs, actions, true))
    return items
sp, sa = load_model(f"{run}/mbrl.safetensors")[:2]
agent = make_agent(sa, sp, "mbrl", env.action_space.low, env.action_space.high, seed=0,
                   planner=planner_config(DEFAULT_PLANNER, precision="bf16"))
for label, pol in (("random", None), ("shipped-planner", lambda o: agent.act(o, env.score_fn()).action)):
    items = eval_set(pol, 0)
    for row, fn in zip(rows, (predict_base, predict_inv)):
        cs = []
        for obs, actions, true in items:
            o = torch.as_tensor(obs).expand(256, -1).double()
            cs.append(_spearman(fn(o, torch.as_tensor(actions, dtype=torch.float32))[:, 0].numpy(), true))
        row[f"ranking_{label}"] = float(np.nanmean(cs))
    print(rows, flush=True)
json.dump(rows, open(out, "w"), indent=1)

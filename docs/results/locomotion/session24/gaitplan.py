"""Crawler MPC over a gait's parameters instead of raw 12-D sequences.
gaitplan.py EVAL(oracle|model|random) H STEPS SEED [MODEL] [ITERS]
Candidate = (period steps in [10,60], swing, lift in [0,1], turn in [-1,1]); actions are the
alternating-tripod gait at the carried phase; the phase advances by 2π/period of the chosen one."""
import sys, json, math, time
import numpy as np, torch, mujoco
from mujoco import rollout
import tasks, tasks.crawler as C
from mole_cli.diagnostics import locomotion as L

torch.set_num_threads(1)
mode, H, steps, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
model_path = sys.argv[5] if len(sys.argv) > 5 else "mole_cli/priors/crawler-cripple/mbrl.safetensors"
iters = int(sys.argv[6]) if len(sys.argv) > 6 else 3
N = int(sys.argv[7]) if len(sys.argv) > 7 else 1000 // iters
LO = np.array([10.0, 0.0, 0.0, -1.0]); HI = np.array([60.0, 1.0, 1.0, 1.0])
hip = np.array([j.endswith("hip") for j in C.JOINT_NAMES])
left = np.array([j.startswith("L") for j in C.JOINT_NAMES])
tripod = np.array([0 if j.split("_")[0] in C.TRIPODS[0] else 1 for j in C.JOINT_NAMES])

def gait_actions(p, phase):  # p (N,4) -> (N,H,12)
    period, swing, lift, turn = (p[:, i:i + 1] for i in range(4))
    phi = phase + 2 * math.pi * np.arange(H)[None] / period  # (N,H)
    phi = phi[..., None] + math.pi * tripod[None, None]       # (N,H,12)
    side = np.where(left, 1 + turn[..., None], 1 - turn[..., None])
    a_hip = swing[..., None] * side * np.sin(phi)
    a_knee = lift[..., None] * np.sign(np.cos(phi))
    # knee j follows its leg's hip phase: same tripod column
    return np.clip(np.where(hip, a_hip, a_knee), -1, 1)

env = tasks.ENVS["crawler"].make("cripple", "normal", max_steps=steps)
rng = np.random.default_rng(seed)
m, fs = env.model, env.frame_skip
spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
state = np.empty(mujoco.mj_stateSize(m, spec)); scratch = [mujoco.MjData(m)]
if mode == "model":
    from mole_cli.io.checkpoint import load_model
    params, model, _ = load_model(model_path)

def evaluate(obs, acts):
    if mode == "oracle":
        ctrl = np.repeat(env.ctrl(acts), fs, axis=1); ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        st, se = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv
        nxt = env.observe_states(st[:, fs - 1:H * fs:fs, 1:1 + nq], st[:, fs - 1:H * fs:fs, 1 + nq:1 + nq + nv], se[:, fs::fs][:, :H])
        nxt = torch.from_numpy(nxt)
        prev = torch.cat([torch.from_numpy(obs).expand(len(acts), 1, -1), nxt[:, :-1]], 1)
        a = torch.from_numpy(acts)
    else:
        a = torch.as_tensor(acts, dtype=torch.float32)
        s = torch.as_tensor(obs, dtype=torch.float32).expand(len(acts), -1)
        out = []
        with torch.no_grad():
            for h in range(H):
                s = model.predict(params, s, a[:, h]); out.append(s)
        nxt = torch.stack(out, 1)
        prev = torch.cat([torch.as_tensor(obs, dtype=torch.float32).expand(len(acts), 1, -1), nxt[:, :-1]], 1)
    return env.score(prev, a, nxt, env.current_command(), "shaped").sum(-1).double().numpy()

phase, best = 0.0, (LO + HI) / 2
def act(obs):
    global phase, best
    if mode == "random":
        p = rng.uniform(LO, HI) if rng.random() < 0.01 else best  # a random gait, re-drawn about every second
        best = p
    else:
        mujoco.mj_getState(m, env.data, state, spec)
        mean, std = best, (HI - LO) / 2
        for it in range(iters):
            cand = np.clip(mean + std * rng.standard_normal((N, 4)), LO, HI) if it else rng.uniform(LO, HI, (N, 4))
            cand[0] = best
            sc = evaluate(obs, gait_actions(cand, phase))
            el = cand[np.argsort(sc)[-max(1, N // 10):]]
            mean, std = el.mean(0), el.std(0) + 1e-3
            top = cand[np.argmax(sc)]
        best = top
        p = best
    a = gait_actions(p[None], phase)[0, 0]
    phase += 2 * math.pi / p[0]
    return a

st = L.run_episode(env, act, steps, seed, f"gait-{mode}-H{H}")
from dataclasses import asdict
print(json.dumps(dict(mode=mode, H=H, iters=iters, **asdict(st), final=best.round(2).tolist())), flush=True)

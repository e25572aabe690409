"""Crawler: ranking of held-action sequences by the shipped plain model (true sim vs model)."""
import math, sys, json
import numpy as np, torch
import mujoco
from mujoco import rollout
import tasks
from mole_cli.io.checkpoint import load_model
from mole_cli.diagnostics.locomotion import held_out_states, com_xy, _spearman

torch.set_num_threads(1)
fam = sys.argv[1] if len(sys.argv) > 1 else "cripple"
envname = "crawler" if fam == "cripple" else "cheetah"
model_file = sys.argv[2]
e = tasks.ENVS[envname].make(fam)
params, model, _ = load_model(model_file, expect_env=envname, expect_family=fam)
m, fs = e.model, e.frame_skip
scratch = [mujoco.MjData(m)]
states = held_out_states(e, 16, 0)
rng = np.random.default_rng(1)
N = 256
for hold, steps in [(1, 10), (2, 10), (2, 20), (5, 20), (5, 40), (10, 40), (1, 40)]:
    rows = []
    for state, obs, task in states:
        e.apply_task(task)
        heading = float(task.command.get("heading", 0.0))
        k = steps // hold
        a0 = rng.uniform(e.action_space.low, e.action_space.high, (N, k, e.action_space.shape[0]))
        actions = np.repeat(a0, hold, axis=1)
        ctrl = np.repeat(e.ctrl(actions), fs, axis=1)
        ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        st, sens = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv
        last = steps * fs - 1
        final = e.observe_states(st[:, last, 1:1 + nq], st[:, last, 1 + nq:1 + nq + nv], sens[:, steps * fs])
        d = np.array([math.cos(heading), math.sin(heading)])
        true = (com_xy(e, final) - com_xy(e, obs)) @ d
        with torch.no_grad():
            s = torch.as_tensor(obs, dtype=torch.float32).expand(N, -1)
            a = torch.as_tensor(actions, dtype=torch.float32)
            for h in range(steps):
                s = model.predict(params, s, a[:, h])
        pred = (com_xy(e, s.double().numpy()) - com_xy(e, obs)) @ d
        rows.append((_spearman(pred, true), true.std(), (pred - true).std(), np.corrcoef(pred, true)[0, 1]))
    r = np.array(rows)
    print(json.dumps(dict(hold=hold, steps=steps, spearman=round(float(r[:, 0].mean()), 3),
                          pearson=round(float(r[:, 3].mean()), 3),
                          true_std_mm=round(1000 * float(r[:, 1].mean()), 2), err_std_mm=round(1000 * float(r[:, 2].mean()), 2))), flush=True)

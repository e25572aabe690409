"""Delayed-knowledge oracle from a recorded trial's state: restore the cheetah's physics state at
step START of RUN's steps.parquet (qpos and qvel are the first 18 observation columns: the whole
state), then plan with the true simulator for STEPS steps under sign-negative motors while the
planner keeps simulating the *normal* motors for the first D steps.
Usage: delayed_from.py RUN START STEPS SEED D [D ...] -> one JSON line per D."""
import json, sys, time
import mujoco, numpy as np, pyarrow.parquet as pq, torch
import tasks
from mole_cli.diagnostics.locomotion import OraclePlanner
from mole_cli.planning.planner import planner_config
from mole_cli.config import DEFAULT_PLANNER

run, START, STEPS, SEED = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
torch.set_num_threads(2)
t = pq.read_table(f"{run}/steps.parquet").to_pandas()
obs0 = np.asarray(t.obs.values[START], dtype=np.float64)  # the observation the method acted on at START
for D in map(int, sys.argv[5:]):
    env = tasks.ENVS["cheetah"].make("malfunction", f"sign-negative:{STEPS}", max_steps=STEPS)
    env.reset(seed=SEED)
    env.data.qpos[:] = obs0[:9]; env.data.qvel[:] = obs0[9:18]
    mujoco.mj_forward(env.model, env.data)
    obs = env._observe(); env._obs = obs
    steps = [0]
    def ctrl(a, D=D):
        scale = 1.0 if steps[0] < D else -1.0
        return np.clip(scale * a, -1, 1)
    planner = OraclePlanner(env, planner_config(DEFAULT_PLANNER), SEED, "shaped")
    planner.env = type("E", (), {"model": env.model, "data": env.data, "frame_skip": env.frame_skip, "ctrl": staticmethod(ctrl),
                                 "observe_states": env.observe_states, "score": env.score,
                                 "current_command": env.current_command})()
    pitch, x, rew, t0 = [], [], [], time.time()
    for i in range(STEPS):
        a = planner(obs)
        obs, r, *_ = env.step(a)
        steps[0] += 1
        pitch.append(obs[2]); x.append(obs[18]); rew.append(r)
    pitch, x, rew = map(np.array, (pitch, x, rew))
    up = np.cos(pitch) > 0
    ff = int(np.argmin(up)) if not up.all() else None
    print(json.dumps({"run": run.rstrip("/").split("/")[-1], "start": START, "D": D, "seed": SEED, "steps": STEPS,
                      "vx_at_start": float(obs0[9]), "pitch_at_start": float(obs0[2]),
                      "upright": float(up.mean()), "first_flip": ff, "ret": float(rew.sum()),
                      "dx": float(x[-1] - x[0]), "max_abs_pitch": float(np.abs(pitch).max()),
                      "wall_s": round(time.time() - t0, 1)}), flush=True)

"""When do the cheetah-malfunction trials first flip? Per trial of a compare run: the first step
not upright, the task then, and the steps since the last task switch.
    python flips.py runs/results-full/cheetah-malfunction/trials > flips.txt"""
import glob, sys
import numpy as np, pandas as pd
import tasks

rows = []
for p in sorted(glob.glob(f"{sys.argv[1]}/cheetah-*/steps.parquet")):
    name = p.split("/")[-2]
    schedule = name.split("-")[1] if not name.startswith("cheetah-sign-negative") else "sign-negative"
    d = pd.read_parquet(p, columns=["task", "obs"])
    env = tasks.ENVS["cheetah"].make("malfunction", schedule)
    up = np.array([bool(env.upright(np.asarray(o))) for o in d.obs])
    down = np.flatnonzero(~up)
    row = dict(trial=name, upright=up.mean(), first_flip=None, task=None, since_switch=None)
    if len(down):
        t, labels = int(down[0]), d.task.to_numpy()
        s = t
        while s > 0 and labels[s - 1] == labels[t]:
            s -= 1
        row.update(first_flip=t, task=labels[t], since_switch=t - s)
    rows.append(row)
df = pd.DataFrame(rows)
print(df.to_string(index=False))
alt = df[df.trial.str.contains("alternate") & df.first_flip.notna()]
print(f"\nalternating schedules: {len(alt)} of {df.trial.str.contains('alternate').sum()} trials flip; "
      f"first flip in a sign-negative segment: {(alt.task == 'sign-negative').sum()}; "
      f"within 100 steps of a switch: {(alt.since_switch < 100).sum()}; "
      f"median steps after the switch: {alt.since_switch.median():.0f}")

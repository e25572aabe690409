import itertools, numpy as np, tasks, tasks.crawler as C
for period, swing, lift in itertools.product([10, 20, 30, 50], [0.5, 1.0], [0.5, 1.0]):
    env = tasks.ENVS["crawler"].make("cripple", "normal")
    env.reset(seed=0); x0 = env.forward_position(); up = 0
    for t in range(400):
        obs, *_ = env.step(C.tripod_gait(t, period, lift, swing)); up += obs[C.UP_Z] > 0.5
    print(period, swing, lift, round((env.forward_position() - x0) / 4.0, 3), up / 400, flush=True)

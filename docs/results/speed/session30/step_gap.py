"""Why `mole bench --breakdown` and `mole bench`'s "MOLe step fp32" row disagreed on Zen 3.

Builds the two agents the two commands build (paper preset, shipped cheetah-malfunction prior,
5 components, fp32) and times their control steps interleaved in one process, plus the bench's
bare `plan fp32` call, so that machine noise hits all three alike. Prints the planner configs,
K and medians (all steps, first 10, last 10).

    .venv/bin/python docs/results/speed/session30/step_gap.py --steps 40
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import tasks
from mole_cli.config import meta_train_config, trial_config
from mole_cli.io.checkpoint import load_model, training_settings
from mole_cli.planning.agent import make_agent
from mole_cli.planning.forward import PlanningForward
from mole_cli.planning.planner import PlannerConfig, make_planner, planner_config
from mole_cli.runtime import configure_cpu
from mole_cli.stages.bench import fill_mixture
from mole_cli.stages.models import shipped_model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    configure_cpu(args.threads)
    path = shipped_model("cheetah", "malfunction", "prior")
    params, model, meta = load_model(path)
    trained = training_settings(meta)
    tc = trial_config(env="cheetah", family="malfunction", schedule="sign-negative", method="mole", seed=0,
                      preset="paper", steps=args.steps, precision="fp32")
    n, horizon = tc.planner_settings().n_candidates, tc.horizon
    variants = {
        "breakdown": dict(k=int(trained["k"]), lr=trained["inner_lr"],
                          planner=planner_config(tc.planner, n_candidates=tc.n_candidates, horizon=tc.horizon,
                                                 precision="fp32")),
        # `mole bench` builds its agent with the preset's meta-training K and make_agent's default step
        "bench": dict(k=meta_train_config("cheetah", "malfunction", "paper").k, lr=0.01,
                      planner=PlannerConfig(n, horizon, "fp32")),
    }
    print(f"threads {torch.get_num_threads()}, prior K {trained['k']}, prior lr {trained['inner_lr']}")
    steps, rng = [], np.random.default_rng(0)
    for name, v in variants.items():
        print(f"{name}: k={v['k']} lr={v['lr']} planner={v['planner']}")
        env = tasks.ENVS["cheetah"].make("malfunction")
        agent = make_agent(model, params, "mole", env.action_space.low, env.action_space.high, seed=0, k=v["k"],
                           lr=v["lr"], planner=v["planner"], mixture={"max_components": 5})
        fill_mixture(agent.method.mixture, params, 5)
        state = {"obs": env.reset(seed=2)[0]}
        for _ in range(2 * v["k"]):
            a = rng.uniform(env.action_space.low, env.action_space.high)
            nxt, *_ = env.step(a)
            agent.observe(state["obs"], a, nxt)
            state["obs"] = nxt
        cmd = env.current_command()

        def step(agent=agent, env=env, state=state, cmd=cmd):
            t0 = time.perf_counter()
            act = agent.act(state["obs"], lambda o, a, nx: env.reward(o, a, nx, cmd))
            t1 = time.perf_counter()
            nxt, *_ = env.step(act.action)
            agent.observe(state["obs"], act.action, nxt)
            state["obs"] = nxt
            return (t1 - t0) * 1e3, (time.perf_counter() - t0) * 1e3

        steps.append((name, step))
    env = tasks.ENVS["cheetah"].make("malfunction")
    obs = torch.as_tensor(env.reset(seed=2)[0], dtype=torch.float32)
    planner = make_planner(PlannerConfig(n, horizon, "fp32"), env.action_space.low, env.action_space.high, seed=0,
                           family=env.action_family())
    forward = PlanningForward(model)
    cmd = env.current_command()

    def plan():
        t0 = time.perf_counter()
        planner.plan(forward.bind(params, "fp32"), lambda o, a, nx: env.reward(o, a, nx, cmd), obs)
        ms = (time.perf_counter() - t0) * 1e3
        return ms, ms

    steps.append(("bench plan", plan))
    for _ in range(3):
        for _, fn in steps:
            fn()
    times = {name: [] for name, _ in steps}
    for _ in range(args.steps):
        for name, fn in steps:
            times[name].append(fn())
    for name, t in times.items():
        act = [a for a, _ in t]
        tot = [b for _, b in t]
        print(f"{name:>10}: act median {statistics.median(act):7.1f} ms (first 10 {statistics.median(act[:10]):7.1f}, "
              f"last 10 {statistics.median(act[-10:]):7.1f}); whole step median {statistics.median(tot):7.1f} ms")


if __name__ == "__main__":
    main()

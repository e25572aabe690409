"""bf16 planning on a CPU: how `mole bench` times it where it is emulated, and whether the bf16
planner picks the fp32 planner's action.

On a CPU without a native bf16 matmul (no AMX or AVX512-BF16) bf16 is emulated, about 30x slower
than fp32 at the planner's shape on an AVX2 Zen 1 (``docs/results/speed.md``): enough calls to say
what it costs there, and no more.
"""

from __future__ import annotations

import numpy as np
import torch

#: Timed calls per bf16 row, and steps of the bf16/fp32 agreement, where bf16 is emulated.
EMULATED_REPEATS = 3
EMULATED_AGREEMENT_STEPS = 20


def bf16_agreement(env, model, params, n: int, horizon: int, steps: int, seed: int = 0,
                   rescore: int | None = None) -> float:
    """Share of the steps of a trial (fp32 MPC driving) where bf16 planning picks the same action.

    Both planners draw the same candidates (same seed, one plan per step each), so a difference
    is the precision's alone. ``rescore``: the bf16 planner's fp32 finalists (default: its default).
    """
    from mole_cli.planning.forward import PlanningForward
    from mole_cli.planning.planner import PlannerConfig, RandomShooting

    forward = PlanningForward(model)
    low, high = torch.as_tensor(env.action_space.low), torch.as_tensor(env.action_space.high)
    p32 = RandomShooting(PlannerConfig(n, horizon, "fp32"), low, high, seed=seed)
    bf16 = PlannerConfig(n, horizon, "bf16") if rescore is None else PlannerConfig(n, horizon, "bf16", rescore)
    p16 = RandomShooting(bf16, low, high, seed=seed)
    obs, _ = env.reset(seed=seed + 11)
    same = 0
    for _ in range(steps):
        cmd = env.current_command()
        o = torch.as_tensor(obs, dtype=torch.float32)
        reward = lambda s, a, nx: env.reward(s, a, nx, cmd)  # noqa: E731
        r32 = p32.plan(forward.bind(params, "fp32"), reward, o)
        r16 = p16.plan(forward.bind(params, "bf16"), reward, o, predict_fp32=forward.bind(params, "fp32"))
        same += bool(torch.equal(r32.action, r16.action))
        obs, *_ = env.step(r32.action.numpy().astype(np.float64))
    return same / steps

"""torch.compile of the bf16 random-shooting rollout, against the eager path the planner runs.

Usage: PYTHONPATH=. python docs/results/speed/session42/compile_plan.py PRIOR [--repeats 30] [--mode default]

Times, interleaved in one process on 2 threads: (a) the eager rollout the planner runs today
(``PlanningForward``'s bf16 pass, H calls on N = 1000 candidates, reward per step, no fp32
re-scoring); (b) the same arithmetic written functionally (bias row and ones column, ReLU,
fp32 states) and compiled as one graph by ``torch.compile`` (inductor, CPU), the weights passed as
inputs so that a plan with new weights does not recompile; (c) the bare hidden-layer matmul at
the bench's 500 and the planner's padded 512 widths. Prints medians, the compile time, and how
well the compiled returns agree with the eager ones (same best candidate, top-16 overlap).
"""

import argparse
import statistics
import time
from pathlib import Path

import torch

from mole_cli.planning.forward import bf16_layers
from mole_cli.runtime import configure_cpu
from mole_cli.stages.bench import _bench_setup

parser = argparse.ArgumentParser()
parser.add_argument("prior", type=Path)
parser.add_argument("--repeats", type=int, default=30)
parser.add_argument("--mode", default="default")
args = parser.parse_args()
configure_cpu(2)

env, model, params, data, mt, tc = _bench_setup("paper", args.prior)
n, horizon = 1000, 10
command = env.current_command()


def reward(o, a, nx):
    return env.reward(o, a, nx, command)


low = torch.as_tensor(env.action_space.low, dtype=torch.float32)
high = torch.as_tensor(env.action_space.high, dtype=torch.float32)
gen = torch.Generator().manual_seed(0)
actions = torch.rand(horizon, n, low.numel(), generator=gen) * (high - low) + low
start = data.obs[0].expand(n, -1).contiguous()

from mole_cli.planning.forward import PlanningForward  # noqa: E402

forward = PlanningForward(model)


def eager() -> torch.Tensor:
    predict = forward.bind(params, "bf16")  # weights cast once per plan, as the agent does
    total = torch.zeros(n)
    state = start
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        for a in actions:
            nxt = predict(state, a).float()
            total.add_(reward(state, a, nxt).float())
            state = nxt
    return total


def bf16_mats(p) -> list[torch.Tensor]:
    """The eager path's layout: bias in an extra input row, a ones column carried forward."""
    return bf16_layers(p, model.normaliser)


n_in0 = params["l0.weight"].shape[1]


def rollout(start: torch.Tensor, actions: torch.Tensor, mats: list[torch.Tensor]) -> torch.Tensor:
    rows = start.shape[0]
    pad = torch.zeros(rows, mats[0].shape[0] - n_in0, dtype=torch.bfloat16)
    pad[:, 0] = 1.0
    total = torch.zeros(rows)
    state = start
    for t in range(actions.shape[0]):
        a = actions[t]
        x = torch.cat([model.network_input(state, a).to(torch.bfloat16), pad], dim=1)
        for i, mat in enumerate(mats):
            x = x @ mat
            if i < len(mats) - 1:
                x = torch.relu(x)
        nxt = state + x.float()
        total = total + reward(state, a, nxt).float()
        state = nxt
    return total


compiled = torch.compile(rollout, mode=None if args.mode == "default" else args.mode, dynamic=False)


def functional_eager() -> torch.Tensor:
    with torch.inference_mode():
        return rollout(start, actions, bf16_mats(params))


def fused() -> torch.Tensor:
    with torch.inference_mode():
        return compiled(start, actions, bf16_mats(params))


t0 = time.perf_counter()
fused()
compile_s = time.perf_counter() - t0
# a second weight set (as after an online step): must not recompile
other = {k: v + 1e-3 for k, v in params.items()}
t0 = time.perf_counter()
with torch.inference_mode():
    compiled(start, actions, bf16_mats(other))
second_s = time.perf_counter() - t0

mm_inputs = {}
for width in (500, 512):
    a = torch.randn(n, width, generator=torch.Generator().manual_seed(1)).to(torch.bfloat16)
    b = torch.randn(width, width, generator=torch.Generator().manual_seed(2)).to(torch.bfloat16)
    mm_inputs[width] = (a, b, torch.empty(n, width, dtype=torch.bfloat16))


def matmul(width: int):
    a, b, out = mm_inputs[width]

    def run():
        for _ in range(20):
            torch.mm(a, b, out=out)
    return run


calls = {"eager (PlanningForward)": eager, "functional, not compiled": functional_eager,
         f"torch.compile ({args.mode})": fused, "matmul bf16 20x 1000x500x500": matmul(500),
         "matmul bf16 20x 1000x512x512": matmul(512)}
times = {k: [] for k in calls}
for name, call in calls.items():
    call()
for _ in range(args.repeats):
    for name, call in calls.items():
        t0 = time.perf_counter()
        call()
        times[name].append(1e3 * (time.perf_counter() - t0))

print(f"compile: first call {compile_s:.1f} s, call with new weights {second_s * 1e3:.1f} ms")
for name, ts in times.items():
    med = statistics.median(ts)
    flop = 20 * 2 * n * (500 if "500x" in name else 512) ** 2 if name.startswith("matmul") else None
    rate = f"  {flop / med / 1e6:.0f} GFLOP/s" if flop else ""
    print(f"{name:32s} median {med:7.2f} ms  (min {min(ts):.2f}){rate}")
ref, got = eager(), fused()
top_ref, top_got = set(torch.topk(ref, 16).indices.tolist()), set(torch.topk(got, 16).indices.tolist())
print(f"best candidate eager {int(ref.argmax())} compiled {int(got.argmax())}; top-16 overlap "
      f"{len(top_ref & top_got)}/16; max |return difference| {float((ref - got).abs().max()):.4f} "
      f"(return spread {float(ref.std()):.3f})")

"""Where a MOLe control step's time goes: `mole bench --breakdown`.

A MOLe agent (5 components, the trial planner of a preset, bf16 or fp32) drives the half-cheetah;
each step is split by wall clock into plan, online update (E+M) and simulation, and the plan and
update are split again with torch's profiler into the operators they ran: the hidden-layer GEMMs,
the small first and last layers (one side of the matrix at most ``SMALL_SIDE``), casts and
copies, the CEM/MPPI bookkeeping (sort, top-k, sampling), autograd nodes, everything else, and
the Python time between operators (the profiled wall time minus the
operators' own time).
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

#: A matmul with an input or output width at most this is a "small layer" (the first layer's
#: S + A inputs, the last layer's S outputs), one whose time is mostly not arithmetic.
SMALL_SIDE = 64

_MATMUL = ("aten::addmm", "aten::mm", "aten::bmm", "aten::matmul", "aten::linear", "aten::baddbmm",
           "mkldnn::", "aten::_weight_int8pack_mm")
_CAST = ("aten::to", "aten::_to_copy", "aten::copy_", "aten::clone", "aten::contiguous", "aten::empty",
         "aten::empty_like", "aten::resize_")
_SEARCH = ("aten::sort", "aten::topk", "aten::argsort", "aten::randn", "aten::normal_", "aten::uniform_",
           "aten::argmax", "aten::max", "aten::gather", "aten::index", "aten::index_select")


@dataclass(frozen=True)
class Part:
    name: str
    ms: float  # per control step
    note: str = ""


def _is(name: str, names: tuple[str, ...]) -> bool:
    """``name`` is one of ``names``, or in a namespace among them (entries ending in "::")."""
    return any(name == n or (n.endswith("::") and name.startswith(n)) for n in names)


def _category(name: str, shapes: list, section: str) -> str:
    if "Backward" in name or name.startswith("autograd::"):
        return "autograd nodes"
    if _is(name, _MATMUL) and section != "plan":
        return "matmuls, forward and backward (K-row windows)"
    if _is(name, _MATMUL):
        dims = [d for s in shapes if s for d in s]
        if dims and min(dims) <= SMALL_SIDE:
            return "small first/last-layer matmuls"
        return "hidden-layer GEMMs"
    if _is(name, _CAST):
        return "casts and copies"
    if _is(name, _SEARCH):
        return "sampling, sort, top-k (planner bookkeeping)"
    return "other operators (activations, reward, elementwise)"


def _operator_split(fn, steps: int, section: str) -> tuple[dict[str, float], float]:
    """Self CPU time per category (ms per call) and the profiled wall time per call."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        wall = (time.perf_counter() - t0) * 1e3 / steps
    out: dict[str, float] = defaultdict(float)
    for evt in prof.key_averages(group_by_input_shape=True):
        out[_category(evt.key, list(evt.input_shapes or []), section)] += evt.self_cpu_time_total / 1e3 / steps
    return dict(out), wall


def breakdown(preset: str = "full", precision: str = "bf16", steps: int = 60, model_file: Path | None = None,
              planner: str | None = None, threads: int | None = None) -> tuple[list[Part], dict]:
    """Parts of a MOLe control step (ms per step, medians of ``steps`` steps) and facts about the run."""
    import tasks
    from mole_cli.config import trial_config
    from mole_cli.io.checkpoint import load_model, training_settings
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.planner import planner_config
    from mole_cli.runtime import configure_cpu
    from mole_cli.stages.bench import fill_mixture
    from mole_cli.stages.models import shipped_model
    from mole_cli.stages.timing import mlp_flop

    configure_cpu(threads)
    path = model_file or shipped_model("cheetah", "malfunction", "prior")
    env = tasks.ENVS["cheetah"].make("malfunction")
    params, model, meta = load_model(path, expect_env="cheetah", expect_obs_dim=env.observation_space.shape[0],
                                     expect_action_dim=env.action_space.shape[0])
    trained = training_settings(meta)
    k = int(trained["k"])
    tc = trial_config(env="cheetah", family="malfunction", schedule="sign-negative", method="mole", seed=0,
                      preset=preset, steps=steps, precision=precision)
    kind = planner or tc.planner
    cfg = planner_config(kind, n_candidates=tc.n_candidates, horizon=tc.horizon, precision=precision)
    agent = make_agent(model, params, "mole", env.action_space.low, env.action_space.high, seed=0, k=k,
                       lr=trained["inner_lr"], planner=cfg, mixture={"max_components": 5})
    fill_mixture(agent.method.mixture, params, 5)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=2)
    for _ in range(2 * k):
        a = rng.uniform(env.action_space.low, env.action_space.high)
        nxt, *_ = env.step(a)
        agent.observe(obs, a, nxt)
        obs = nxt
    state = {"obs": obs}
    cmd = env.current_command()

    def reward(o, a, nx):
        return env.reward(o, a, nx, cmd)

    plan_ms, update_ms, sim_ms, total_ms = [], [], [], []

    def control_step(record: bool = True) -> None:
        t0 = time.perf_counter()
        step = agent.act(state["obs"], reward)
        t1 = time.perf_counter()
        nxt, *_ = env.step(step.action)
        t2 = time.perf_counter()
        agent.observe(state["obs"], step.action, nxt)
        t3 = time.perf_counter()
        state["obs"] = nxt
        if record:
            plan_ms.append((t1 - t0) * 1e3)
            sim_ms.append((t2 - t1) * 1e3)
            update_ms.append((t3 - t2) * 1e3)
            total_ms.append((t3 - t0) * 1e3)

    for _ in range(10):
        control_step(record=False)
    for _ in range(steps):
        control_step()
    med = step_parts(np.array(total_ms), {"plan": plan_ms, "update": update_ms, "simulate": sim_ms})

    parts = [Part("whole step (median)", med["total"], f"{kind} planner, {precision}, 5 components, K = {k}")]
    n_prof = max(10, steps // 3)
    last = {"action": np.zeros(env.action_space.shape[0])}

    def plan_only() -> None:
        last["action"] = agent.act(state["obs"], reward).action

    def update_only() -> None:
        agent.observe(state["obs"], last["action"], state["obs"])

    walls = {}
    for label, fn, wall_median in (("plan", plan_only, med["plan"]), ("E+M update", update_only, med["update"])):
        ops, profiled = _operator_split(fn, n_prof, label)
        walls[label] = profiled
        scale = wall_median / profiled if profiled > 0 else 1.0  # the profiler's own overhead factored out
        parts.append(Part(f"{label} (wall)", wall_median))
        for name, ms in sorted(ops.items(), key=lambda kv: -kv[1]):
            parts.append(Part(f"  {name}", ms * scale))
        parts.append(Part("  Python between operators", max(0.0, profiled - sum(ops.values())) * scale,
                          "profiled wall minus the operators' own time"))
    parts.append(Part("simulate (wall)", med["simulate"], "MuJoCo step and observation"))
    facts = dict(model=str(path), planner=kind, precision=precision, steps=steps, threads=torch.get_num_threads(),
                 profiled_wall_ms=walls,
                 plan_gflop=cfg.iterations * cfg.horizon
                 * mlp_flop(cfg.n_candidates, list(model.config.layer_sizes)) / 1e9)
    env.close()
    return parts, facts


def step_parts(total_ms: np.ndarray, parts_ms: dict[str, list[float]]) -> dict[str, float]:
    """The median whole step, split between its timed parts by their mean share of the step over
    the steps in its middle half (between the quartiles of the whole). The parts then add up to the
    median exactly; medians of the parts taken one by one need not, and drift apart under load."""
    parts = {name: np.asarray(v, dtype=float) for name, v in parts_ms.items()}
    low, high = np.quantile(total_ms, [0.25, 0.75])
    middle = (total_ms >= low) & (total_ms <= high)
    whole = float(np.median(total_ms))
    shares = {name: float(np.mean(v[middle] / total_ms[middle])) for name, v in parts.items()}
    norm = sum(shares.values())  # 1 up to rounding: the parts tile each step
    return {"total": whole, **{name: whole * share / norm for name, share in shares.items()}}


def render(parts: list[Part]) -> str:
    total = parts[0].ms
    lines = ["| part | ms per step | share | note |", "|---|---|---|---|"]
    for p in parts:
        lines.append(f"| {p.name} | {p.ms:.2f} | {p.ms / total:.0%} | {p.note} |")
    return "\n".join(lines)


def breakdown_command(preset: str, precision: str, steps: int, model_file: Path | None, threads: int | None,
                      json_out: Path | None, force: bool = False) -> None:
    """`mole bench --breakdown`: checks, the table on stdout, the parts as JSON with ``json_out``."""
    import json

    import typer

    from mole_cli.errors import MoleError
    from mole_cli.options import check_threads
    from mole_cli.runtime import check_output_file

    check_threads(threads)
    if model_file is not None and not model_file.exists():
        raise MoleError(f"model file {model_file} does not exist")
    if json_out is not None:
        check_output_file(json_out, force)
    parts, facts = breakdown(preset if preset != "test" else "full", precision, steps, model_file=model_file,
                             threads=threads)
    typer.echo(render(parts))
    if json_out is not None:
        json_out.write_text(json.dumps({"parts": [p.__dict__ for p in parts], "facts": facts}, indent=1))

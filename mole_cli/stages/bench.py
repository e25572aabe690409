"""`mole bench`: what this machine can do, measured in one run after warm-up.

Every speed claim of the project is reproduced here. Each row is a median over repeats (with min
and max); rows that do matrix work also give GFLOP/s and the fraction of the same run's plain
matmul throughput at the planner's shapes, so a figure reads against what the CPU can do right
now rather than against another day's machine. The MOLe step rows give the real-time factor at
the task's control rate (paper: 20 Hz).

Rows:
- ``matmul fp32|bf16``: (N x H) @ (H x H), the planner's hidden-layer shape (N candidates).
- ``plan fp32|bf16``: one random-shooting plan, N candidates x horizon through the MLP + reward;
  ``plan cem|mppi fp32|bf16``: one CEM / MPPI plan at its default budget (the same model evaluations).
- ``E+M n components``: one online mixture step on K transitions (also: E step in one vmap call,
  and a posterior spread over all components).
- ``MAML meta-step loop|vmap|low-rank``: one second-order meta-step over the task batch (per-task
  autograd loop, torch.func vmap over tasks, and the MLP's low-rank form that meta-training uses).
- ``simulate``: one half-cheetah control step (MuJoCo, the task's substeps per control step).
- ``MOLe step fp32|bf16``: plan + online step (5 components) + simulation, as in a trial.
Plus the bf16/fp32 agreement: the share of steps of a trial where both precisions pick the same
first action from the same candidates.

Where bf16 is emulated (no native bf16 matmul) its rows and the agreement are shortened
(:mod:`mole_cli.stages.bench_bf16`).
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from mole_cli.runtime import (
    BF16_CPU_FLAGS,
    atomic_write_bytes,
    configure_cpu,
    native_bf16,
)
from mole_cli.stages.bench_bf16 import (
    EMULATED_AGREEMENT_STEPS,
    EMULATED_REPEATS,
    bf16_agreement,
)
from mole_cli.stages.timing import (
    mlp_flop,
    time_calls,
    time_interleaved,
    time_interleaved_groups,
)


@dataclass
class Row:
    name: str
    times_ms: list[float]
    gflop: float | None = None  # work per call, GFLOP
    reference: str | None = None  # the matmul row this row's throughput is a fraction of
    note: str = ""
    median_ms: float = field(init=False)

    def __post_init__(self) -> None:
        self.median_ms = statistics.median(self.times_ms)

    @property
    def gflops(self) -> float | None:
        return None if self.gflop is None else self.gflop / (self.median_ms / 1e3)


@dataclass
class BenchReport:
    preset: str
    threads: int
    rows: list[Row]
    facts: dict[str, Any]

    def row(self, name: str) -> Row:
        return next(r for r in self.rows if r.name == name)

    def fraction(self, r: Row) -> float | None:
        if r.gflops is None or r.reference is None:
            return None
        return r.gflops / self.row(r.reference).gflops

    def to_json(self) -> dict[str, Any]:
        rows = []
        for r in self.rows:
            d = asdict(r)
            d.update(min_ms=min(r.times_ms), max_ms=max(r.times_ms), gflops=r.gflops, fraction_of_matmul=self.fraction(r))
            rows.append(d)
        return {"preset": self.preset, "threads": self.threads, "rows": rows, "facts": self.facts}


def _bench_setup(preset: str, model_file: Path | None = None):
    """The half-cheetah, a model (the preset's size with random weights, or ``model_file``) and
    the trial settings."""
    import tasks
    from mole_cli.config import meta_train_config, trial_config
    from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
    from mole_cli.learning.transitions import Transitions
    from mole_cli.stages.models import model_config_for

    mt = meta_train_config("cheetah", "malfunction", preset)
    # k and lr as a trial of a prior trained with this preset resolves them
    tc = trial_config(env="cheetah", family="malfunction", schedule="normal", method="mole", seed=0,
                      preset=preset, steps=1, k=mt.k, lr=mt.inner_lr)
    env = tasks.ENVS["cheetah"].make("malfunction")
    mcfg = model_config_for(env, mt.hidden)
    gen = torch.Generator().manual_seed(0)
    obs, _ = env.reset(seed=0)
    rows = []
    rng = np.random.default_rng(0)
    for _ in range(400):  # realistic normaliser statistics: a short random rollout
        a = rng.uniform(env.action_space.low, env.action_space.high)
        nxt, *_ = env.step(a)
        rows.append((obs, a, nxt))
        obs = nxt
    data = Transitions(*(torch.as_tensor(np.stack(c), dtype=torch.float32) for c in zip(*rows)))
    if model_file is not None:
        from mole_cli.io.checkpoint import load_model

        params, model, _ = load_model(model_file, expect_env="cheetah", expect_obs_dim=mcfg.obs_dim,
                                      expect_action_dim=mcfg.action_dim)
        mt = meta_train_config("cheetah", "malfunction", preset, hidden=model.config.hidden_sizes)
    else:
        model = DynamicsModel(mcfg, Normaliser.fit(data, mcfg))
        params = init_params(mcfg, gen)
    return env, model, params, data, mt, tc


def fill_mixture(mix, params, count: int, scale: float = 3e-2) -> None:
    """Give a fresh mixture ``count`` perturbed copies of ``params``, as if it had run a while."""
    gen = torch.Generator().manual_seed(count)
    mix.set_components([{k: v + scale * torch.randn(v.shape, generator=gen) for k, v in params.items()}
                        for _ in range(count)])
    mix.t = 1
    mix.crp.record(torch.full((count,), 1.0 / count, dtype=torch.float64))


def run_bench(preset: str = "paper", repeats: int = 30, threads: int | None = None,
              agreement_steps: int = 200, model_file: Path | None = None,
              log: Callable[[str], None] = lambda s: None) -> BenchReport:
    """Measure every row in one process; ``threads`` torch threads (default: one per core).

    ``model_file``: a trained cheetah model to bench with (its architecture replaces the
    preset's); default random weights of the preset's size, which time the same but make the
    bf16/fp32 agreement a statement about an untrained model.
    """
    import tasks
    from mole_cli.learning.maml import make_optimizer, meta_step
    from mole_cli.online.mixture import MixtureConfig, OnlineMixture
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.forward import PlanningForward
    from mole_cli.planning.planner import (
        PLANNERS,
        PlannerConfig,
        make_planner,
        planner_config,
    )

    configure_cpu(threads)
    threads = torch.get_num_threads()
    native = native_bf16()
    bf16_repeats = repeats if native else min(repeats, EMULATED_REPEATS)
    if not native:
        agreement_steps = min(agreement_steps, EMULATED_AGREEMENT_STEPS)
        log(f"bf16 is emulated on this CPU (no {' or '.join(BF16_CPU_FLAGS)}): its rows get "
            f"{bf16_repeats} calls each and the agreement {agreement_steps} steps")
    env, model, params, data, mt, tc = _bench_setup(preset, model_file)
    n, horizon, hidden = tc.planner_settings().n_candidates, tc.horizon, list(mt.hidden)
    rows: list[Row] = []
    command = env.current_command()

    def reward(o, a, nx):
        return env.reward(o, a, nx, command)

    # Matmul at the planner's hidden-layer shape: the practical limit the planner is judged by.
    width, reps = hidden[0], 20  # one timed call = 20 matmuls, so timer overhead does not count
    mms = []
    for dtype in (torch.float32, torch.bfloat16):
        a = torch.randn(n, width, generator=torch.Generator().manual_seed(1)).to(dtype)
        b = torch.randn(width, width, generator=torch.Generator().manual_seed(2)).to(dtype)
        out = torch.empty(n, width, dtype=dtype)

        def mm(a=a, b=b, out=out):
            for _ in range(reps):
                torch.mm(a, b, out=out)

        mms.append(mm)

    # The plan step. Its work: horizon x (MLP forward over N candidates); the reward is negligible.
    sizes = [len(model.config.input_keep or range(model.config.obs_dim)) + model.config.action_dim, *hidden,
             model.config.obs_dim]
    plan_gflop = horizon * mlp_flop(n, sizes) / 1e9
    obs = torch.as_tensor(data.obs[0])
    plans, plan_rows = [], []
    for kind in (k for k in PLANNERS if k != "gait" or env.action_family() is not None):
        for precision in ("fp32", "bf16"):
            cfg = (PlannerConfig(n, horizon, precision) if kind == "rs"
                   else planner_config(kind, horizon=horizon, precision=precision))
            planner = make_planner(cfg, env.action_space.low, env.action_space.high, seed=0,
                                   family=env.action_family())
            forward = PlanningForward(model)

            def plan(planner=planner, precision=precision, forward=forward):
                # As the agent does: weights bound (bf16: cast) once per plan.
                planner.plan(forward.bind(params, precision), reward, obs,
                             predict_fp32=forward.bind(params, "fp32") if precision != "fp32" else None)

            plans.append(plan)
            name = f"plan {precision}" if kind == "rs" else f"plan {kind} {precision}"
            gflop = cfg.iterations * horizon * mlp_flop(cfg.n_candidates, sizes) / 1e9
            note = (f"{cfg.n_candidates} candidates x horizon {horizon}" if kind == "rs" else
                    f"{cfg.iterations} x {cfg.n_candidates} candidates x horizon {horizon}")
            plan_rows.append((name, gflop, f"matmul {precision}", note))
    # The peer a user would pick instead, timed in the same interleaved group as mole's planners.
    from mole_cli.stages.bench_peers import peer_plans

    for plan, row in peer_plans(model, params, reward, obs, env, horizon, sizes, log):
        plans.append(plan)
        plan_rows.append(row)
    # Matmuls and plans in one interleaved group: a plan's fraction of the matmul limit is then
    # measured against the same minutes of this (shared, noisy) machine.
    slow = [False, True] + [row[2] == "matmul bf16" for row in plan_rows]
    timed = time_interleaved_groups(mms + plans, slow, repeats, bf16_repeats)
    for name, times in zip(("fp32", "bf16"), timed[:2]):
        rows.append(Row(f"matmul {name}", times, gflop=reps * 2 * n * width * width / 1e9,
                        note=f"({n} x {width}) @ ({width} x {width})"))
        log(f"matmul {name}: {rows[-1].gflops:.0f} GFLOP/s")
    for (name, gflop, reference, note), times in zip(plan_rows, timed[2:]):
        rows.append(Row(name, times, gflop=gflop, reference=reference, note=note))
        log(f"{name}: {rows[-1].median_ms:.1f} ms")

    # The online E+M step for 1..5 components, K transitions. Components differ as after a trial
    # has met several tasks, so one explains the window (the usual case); the "all updated" row
    # sets min_update_prob = 0, so every component takes its M step (the paper's literal cost).
    k = tc.k
    window, older = data[100:100 + k], data[100 + k:100 + 2 * k]
    cases = [(c, False, 1e-6, "") for c in range(1, 6)] + [(5, True, 1e-6, " vmap"), (5, False, 0.0, " all updated")]
    steps, counts = [], []
    for count, vectorize, min_prob, label in cases:
        mix = OnlineMixture(model.loss, params, MixtureConfig(max_components=count, vectorize=vectorize,
                                                              min_update_prob=min_prob), model.config.obs_dim)
        fill_mixture(mix, params, count)
        updated: list[int] = []

        def em_step(mix=mix, updated=updated):
            updated.append(int((mix.step(window, older).probs >= mix.config.min_update_prob).sum()))

        steps.append(em_step)
        counts.append(updated)
    for (count, vectorize, _, label), times, updated in zip(cases, time_interleaved(steps, repeats), counts):
        rows.append(Row(f"E+M {count} component{'s' if count > 1 else ''}{label}", times,
                        note=f"K = {k}; {statistics.mean(updated[-repeats:]):.1f} updated per step"
                             f"{', E step in one vmap call' if vectorize else ''}"))
    log(f"E+M 1 -> 5 components: {rows[-7].median_ms:.2f} -> {rows[-3].median_ms:.2f} ms "
        f"(all updated: {rows[-1].median_ms:.2f} ms)")

    # One MAML meta-step over the task batch (second order), per-task loop against vmap.
    gen = torch.Generator().manual_seed(3)
    starts = torch.randint(0, len(data) - mt.k - mt.m, (mt.meta_batch,), generator=gen)
    idx = starts[:, None] + torch.arange(mt.k + mt.m)
    tasks_batch = data[idx]
    variants = (("loop", False, False), ("vmap", True, False), ("low-rank", True, True))
    metas = []
    for _, vectorised, lowrank in variants:
        theta = {kk: v.clone() for kk, v in params.items()}
        opt = make_optimizer(theta, mt.outer_lr)
        metas.append(lambda theta=theta, opt=opt, v=vectorised, lr=lowrank: meta_step(
            model, theta, opt, tasks_batch, mt.k, mt.m, mt.inner_lr, False, v, lr, with_pre=False))
    for (label, _, _), times in zip(variants, time_interleaved(metas, max(5, repeats // 2))):
        rows.append(Row(f"MAML meta-step {label}", times,
                        note=f"{mt.meta_batch} tasks, K = {mt.k}, M = {mt.m}, second order"))
        log(f"{rows[-1].name}: {rows[-1].median_ms:.1f} ms")

    # One simulated control step.
    env.reset(seed=1)
    act_rng = np.random.default_rng(1)
    actions = act_rng.uniform(env.action_space.low, env.action_space.high, size=(1000, env.action_space.shape[0]))
    counter = iter(range(10**9))

    def sim():
        i = next(counter)
        if i and i % 900 == 0:
            env.reset(seed=i)
        env.step(actions[i % 1000])

    substeps = env.frame_skip
    rows.append(Row("simulate", time_calls(sim, repeats * 10),
                    note=f"half-cheetah, {substeps} MuJoCo substep{'s' if substeps != 1 else ''} per control step"))

    # Whole MOLe control steps with 5 components: plan + online step + simulation.
    facts: dict[str, Any] = {"control_dt_s": float(env.dt), "plan_gflop": plan_gflop,
                             "model": str(model_file) if model_file else f"random weights, {preset} preset size",
                             "hidden": list(hidden), "n_candidates": n, "horizon": horizon}
    control_steps = []
    for precision in ("fp32", "bf16"):
        trial_env = tasks.ENVS["cheetah"].make("malfunction")  # one simulator per agent
        agent = make_agent(model, params, "mole", trial_env.action_space.low, trial_env.action_space.high, seed=0,
                           k=k, planner=PlannerConfig(n, horizon, precision), mixture={"max_components": 5})
        fill_mixture(agent.method.mixture, params, 5)
        state = {"obs": trial_env.reset(seed=2)[0]}
        for _ in range(2 * k):
            a = act_rng.uniform(trial_env.action_space.low, trial_env.action_space.high)
            nxt, *_ = trial_env.step(a)
            agent.observe(state["obs"], a, nxt)
            state["obs"] = nxt

        def control_step(agent=agent, state=state, env=trial_env):
            cmd = env.current_command()
            step = agent.act(state["obs"], lambda o, a, nx: env.reward(o, a, nx, cmd))
            nxt, *_ = env.step(step.action)
            agent.observe(state["obs"], step.action, nxt)
            state["obs"] = nxt

        control_steps.append(control_step)
    for precision, times in zip(("fp32", "bf16"), time_interleaved_groups(control_steps, [False, True], repeats, bf16_repeats)):
        rows.append(Row(f"MOLe step {precision}", times, note="plan + E+M (5 components) + simulate"))
        log(f"MOLe step {precision}: {rows[-1].median_ms:.1f} ms")
    facts["bf16_native"] = native or "emulated"
    facts["bf16_agreement_steps"] = agreement_steps
    facts["bf16_same_first_action"] = bf16_agreement(env, model, params, n, horizon, agreement_steps)
    facts["bf16_same_first_action_no_rescore"] = bf16_agreement(env, model, params, n, horizon, agreement_steps,
                                                                rescore=0)
    log(f"bf16 picks the fp32 action on {100 * facts['bf16_same_first_action']:.1f}% of steps "
        f"({100 * facts['bf16_same_first_action_no_rescore']:.1f}% without fp32 re-scoring)")
    env.close()
    return BenchReport(preset, threads, rows, facts)


def render(report: BenchReport):
    from rich.table import Table

    dt_ms = 1e3 * report.facts["control_dt_s"]
    table = Table(title=f"mole bench: preset {report.preset}, {report.threads} torch thread(s)")
    for col in ("what", "median ms", "min", "max", "GFLOP/s", "of matmul", "real-time x", "note"):
        table.add_column(col, justify="left" if col in ("what", "note") else "right")
    for r in report.rows:
        frac = report.fraction(r)
        rt = f"{dt_ms / r.median_ms:.2f}" if r.name.startswith("MOLe step") else ""
        table.add_row(r.name, f"{r.median_ms:.2f}", f"{min(r.times_ms):.2f}", f"{max(r.times_ms):.2f}",
                      "" if r.gflops is None else f"{r.gflops:.0f}", "" if frac is None else f"{100 * frac:.0f}%",
                      rt, r.note)
    return table


def ratios(report: BenchReport) -> dict[str, float]:
    """The headline ratios of a bench run (speed-ups and real-time factors), from one run."""
    med = {r.name: r.median_ms for r in report.rows}
    return {
        "plan fp32 / matmul fp32 throughput": report.fraction(report.row("plan fp32")),
        "plan bf16 time / plan fp32 time": med["plan bf16"] / med["plan fp32"],
        "bf16 same first action": report.facts["bf16_same_first_action"],
        "bf16 same first action, no fp32 re-scoring": report.facts["bf16_same_first_action_no_rescore"],
        "E+M 5 / 1 components": med["E+M 5 components"] / med["E+M 1 component"],
        "E+M 5 all updated / 1 components": med["E+M 5 components all updated"] / med["E+M 1 component"],
        "MAML loop / vmap": med["MAML meta-step loop"] / med["MAML meta-step vmap"],
        "MAML loop / low-rank (the default)": med["MAML meta-step loop"] / med["MAML meta-step low-rank"],
        "MOLe step bf16 median ms": med["MOLe step bf16"],
        "MOLe step fp32 median ms": med["MOLe step fp32"],
        **({"peer torchrl cem time / plan cem fp32 time": med["peer torchrl cem fp32"] / med["plan cem fp32"]}
           if "peer torchrl cem fp32" in med else {}),
    }


def write_json(report: BenchReport, path: Path) -> Path:
    body = {**report.to_json(), "ratios": ratios(report)}
    return atomic_write_bytes(path, (json.dumps(body, indent=2, allow_nan=False,
                                                default=lambda x: None if x is None else float(x)) + "\n").encode())


def sweep_speedup(workers: tuple[int, ...] = (1, 2), trials: int = 8, steps: int = 100,
                  out: Path | None = None, repeats: int = 1) -> dict[int, list[float]]:
    """Wall times of one fixed `compare` sweep (shipped cheetah models) per worker count.

    With ``repeats`` > 1 the worker counts alternate in mirrored rounds (1, 2, 2, 1, ...), so a
    host that speeds up or slows down during the minutes this takes biases neither count.
    """
    import tempfile

    from mole_cli.stages.compare import run_compare

    times: dict[int, list[float]] = {w: [] for w in workers}
    with tempfile.TemporaryDirectory(prefix="mole-bench-") as tmp:
        for r in range(repeats):
            for w in (workers if r % 2 == 0 else workers[::-1]):
                t0 = time.perf_counter()
                run_compare(env="cheetah", schedules="alternate500", methods="mole,kshot,continued,mbrl",
                            seeds=max(1, trials // 4), steps=steps, workers=w, threads=1,
                            out=Path(out or tmp) / f"workers-{w}-round-{r}", echo=False)
                times[w].append(time.perf_counter() - t0)
    return times

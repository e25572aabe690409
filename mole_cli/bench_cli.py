"""`mole bench`: matmul, planner, online step, MAML, simulation and whole MOLe steps timed here."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Annotated, Literal, Optional

import typer

from mole_cli.errors import MoleError
from mole_cli.options import PresetOpt, ThreadsOpt, check_positive, check_threads
from mole_cli.planning.planner import PRECISIONS
from mole_cli.runtime import check_output_file, resolve_precision

#: Options of one mode only: the full bench times fp32 and bf16 both, the breakdown runs no sweep.
_FULL_ONLY, _BREAKDOWN_ONLY = ("sweep", "sweep_repeats"), ("precision",)


def _given(ctx: typer.Context, names: tuple[str, ...]) -> list[str]:
    return ["--" + n.replace("_", "-") for n in names
            if getattr(ctx.get_parameter_source(n), "name", "") == "COMMANDLINE"]


def bench(
    ctx: typer.Context,
    preset: PresetOpt = "paper",
    repeats: Annotated[int, typer.Option(help="Timed calls per row (after warm-up).")] = 40,
    threads: ThreadsOpt = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Also write every figure to this JSON file.")] = None,
    sweep: Annotated[bool, typer.Option("--sweep", help="Also time a fixed compare sweep with 1 and 2 workers.")] = False,
    sweep_repeats: Annotated[int, typer.Option(help="Rounds of the --sweep, worker counts alternating 1, 2, 2, 1, ... (its speed-up: ratio of medians).")] = 2,
    model: Annotated[Optional[Path], typer.Option(help="A trained cheetah model (.safetensors) to bench with \\[default: random weights of the preset's size].")] = None,
    breakdown: Annotated[bool, typer.Option("--breakdown", help="Only split a MOLe control step (shipped cheetah-malfunction prior or --model, the preset's trial planner) into plan, E+M and simulation, and each into the operators it ran.")] = False,
    precision: Annotated[Literal[("auto", *PRECISIONS)], typer.Option("--precision", help="With --breakdown: the planner precision (auto: bf16 where the CPU multiplies bf16 natively, fp32 elsewhere).")] = "auto",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --json file.")] = False,
) -> None:
    """Measure matmul, planner, online step, MAML, simulation and whole MOLe steps on this machine."""
    check_positive("repeats", repeats)
    stray = _given(ctx, _FULL_ONLY) if breakdown else _given(ctx, _BREAKDOWN_ONLY)
    if stray:
        raise MoleError(f"{', '.join(stray)} {'does' if len(stray) == 1 else 'do'} not apply "
                        + ("with --breakdown (it times one MOLe step, no sweep)" if breakdown
                           else "without --breakdown (the full bench times fp32 and bf16 both)"))
    if breakdown:
        from mole_cli.stages.bench_breakdown import breakdown_command

        breakdown_command(preset, resolve_precision(precision), repeats, model, threads, json_out, force)
        return
    check_threads(threads)
    check_positive("sweep-repeats", sweep_repeats)
    if json_out is not None:
        check_output_file(json_out, force)
    from rich.console import Console

    from mole_cli.progress import stderr_console
    from mole_cli.stages import bench as b

    if model is not None and not model.exists():
        raise MoleError(f"model file {model} does not exist")
    report = b.run_bench(preset, repeats, threads, model_file=model, log=lambda s: stderr_console().print(s))
    console = Console() if Console().is_terminal else Console(width=160)
    console.print(b.render(report))
    for name, value in b.ratios(report).items():
        console.print(f"{name}: {value:.3f}")
    if sweep:
        runs = b.sweep_speedup(repeats=sweep_repeats)
        times = {w: statistics.median(t) for w, t in runs.items()}
        report.facts["sweep_seconds"] = {str(k): v for k, v in times.items()}  # medians
        report.facts["sweep_runs_seconds"] = {str(k): v for k, v in runs.items()}
        each = "; ".join(f"{w} worker{'s' if w > 1 else ''} " + ", ".join(f"{x:.1f}" for x in t) + " s"
                         for w, t in runs.items())
        console.print(f"compare sweep ({each}): median 1 worker {times[1]:.1f} s, 2 workers {times[2]:.1f} s, "
                      f"speed-up {times[1] / times[2]:.2f}x")
    if json_out is not None:
        typer.echo(str(b.write_json(report, json_out)))

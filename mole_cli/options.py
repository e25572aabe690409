"""Command-line options shared by several commands, and the checks of their values, run before a
stage starts so that a bad value is one line and exit code 2 with nothing written."""

from __future__ import annotations

from typing import Annotated, Literal, Optional, Sequence

import typer

from mole_cli.config import working_horizon
from mole_cli.errors import MoleError, unknown_choice
from mole_cli.learning.action_gain import ADAPT, GAIN_LR
from mole_cli.learning.online_optimizer import ADAM_LR, PAPER_OPTIMIZER
from mole_cli.planning.planner import PLANNERS, PRECISIONS
from tasks.base import HEIGHT_REFERENCES, SCORES


def envs():
    import tasks

    return tasks.ENVS


def env_names() -> str:
    return ", ".join(envs().names())


def method_names() -> str:
    from mole_cli.online.methods import METHODS

    return ", ".join(METHODS)


def check_env(env: str, family: str | None = None):
    spec = envs()[env]
    if family is not None:
        spec.family(family)
    return spec


def check_positive(name: str, value: int | None) -> None:
    if value is not None and value <= 0:
        raise MoleError(f"--{name} must be a positive integer, got {value}")


def check_at_most(name: str, value: int | None, limit: int) -> None:
    if value is not None and value > limit:
        raise MoleError(f"--{name} must be at most {limit:,}, got {value:,}")


#: More torch threads than this is a typo, not a machine (thread creation fails long before).
THREAD_LIMIT = 512


def check_threads(value: int | None) -> None:
    """``--threads``: a positive integer, at most ``THREAD_LIMIT``."""
    check_positive("threads", value)
    if value is not None and value > THREAD_LIMIT:
        raise MoleError(f"--threads must be at most {THREAD_LIMIT}, got {value}")


def check_steps(value: int | None) -> None:
    """A positive step count no longer than the longest trial (``tasks.schedule.MAX_STEPS``)."""
    from tasks.schedule import MAX_STEPS

    check_positive("steps", value)
    if value is not None and value > MAX_STEPS:
        raise MoleError(f"--steps {value} is too long; at most {MAX_STEPS:,}")


def check_k(value: int | None) -> None:
    """A support window K no longer than the longest trial: K transitions are the trial's warm-up."""
    from tasks.schedule import MAX_STEPS

    check_at_most("k", value, MAX_STEPS)


#: Each online option of ``trial`` and the ``MethodConfig`` setting it sets (the actuator gains are
#: part of the online step: a method without one adapts no gains either).
METHOD_OPTIONS = (("--lr", "adapt_lr"), ("--online-steps", "online_steps"), ("--max-grad-norm", "max_grad_norm"),
                   ("--mixture", "mixture"), ("--online-optimizer", "optimizer"), ("--online-anchor", "anchor"),
                   ("--adapt", "adapt_lr"), ("--gain-lr", "adapt_lr"))


def check_method_options(methods: str | Sequence[str], given: dict[str, object], shown: str | None = None) -> None:
    """Refuse online options (``given``: flag -> value, None or "" when not given) that no method of
    ``methods`` (one name, or a sweep's list) reads, rather than ignore them; ``shown`` is a single
    method's name in the message (default its own). (Model files may be given: a run records both.)"""
    from mole_cli.online.methods import METHOD_SETTINGS

    names = [methods] if isinstance(methods, str) else list(methods)
    reads = frozenset().union(*(METHOD_SETTINGS[m] for m in names))
    stray = [flag for flag, field in METHOD_OPTIONS if given.get(flag) not in (None, "") and field not in reads]
    if not stray:
        return
    own = [flag for flag, field in METHOD_OPTIONS if field in reads]
    one = len(names) == 1
    which = f"method {shown or names[0]}" if one else f"any of the methods {', '.join(names)}"
    if own:
        detail = f"{'its' if one else 'their'} online options: {', '.join(own)}"
    else:
        detail = "it never adapts" if one else "they never adapt"
    raise MoleError(f"{', '.join(stray)} {'does' if len(stray) == 1 else 'do'} not apply to {which} ({detail}); "
                    f"drop {'it' if len(stray) == 1 else 'them'}")


def check_lr(name: str, value: float | None, zero_ok: bool = False) -> None:
    import math

    if value is not None and not (math.isfinite(value) and (value > 0 or (zero_ok and value == 0))):
        raise MoleError(f"--{name} must be a finite number {'>=' if zero_ok else '>'} 0, got {value}")


def check_online(methods: str | Sequence[str], lr: float | None, gain_lr: float | None, k: int | None,
                 online_steps: int | None, max_grad_norm: float | None = None, mixture: str = "",
                 optimizer: str | None = None, anchor: float | None = None, adapt: str | None = None) -> dict:
    """The online-step options of ``trial`` (one method) and ``compare`` (its methods), ``None``
    where not given: each checked, and refused where no method reads it; returns the parsed
    ``--mixture`` settings."""
    from mole_cli.online.mixture_config import parse_mixture_settings

    settings = parse_mixture_settings(mixture)
    check_lr("lr", lr, zero_ok=True)
    check_lr("max-grad-norm", max_grad_norm, zero_ok=True)
    check_lr("gain-lr", gain_lr, zero_ok=True)
    check_positive("k", k)
    check_k(k)
    check_positive("online-steps", online_steps)
    if optimizer is not None:
        from mole_cli.learning.online_optimizer import parse_optimizer

        parse_optimizer(optimizer)
    if anchor is not None:
        from mole_cli.learning.online_optimizer import check_anchor

        check_anchor(anchor, "--online-anchor")
    check_method_options(methods, {"--lr": lr, "--online-steps": online_steps, "--max-grad-norm": max_grad_norm,
                                   "--mixture": mixture, "--online-optimizer": optimizer, "--online-anchor": anchor,
                                   "--adapt": adapt, "--gain-lr": gain_lr})
    return settings


#: Upper bounds of the planner's size: a plan keeps a few (candidates, 512) activations and
#: (horizon, candidates, actions) samples in memory, so 100,000 candidates (100x the paper's) take
#: about 1 GB; 1,000 steps is 10 s of lookahead at the cheetah's 100 Hz.
MAX_CANDIDATES, MAX_HORIZON = 100_000, 1_000


def check_planning(candidates: int | None, horizon: int | None, device: str | None = None) -> None:
    """The planning options every command that plans shares (``None``: not given). Planner, score
    and precision are typed choices (``PlannerOpt``, ``ScoreOpt``, ``PrecisionOpt``): the CLI parser
    refuses anything else."""
    check_positive("candidates", candidates)
    check_positive("horizon", horizon)
    check_at_most("candidates", candidates, MAX_CANDIDATES)
    check_at_most("horizon", horizon, MAX_HORIZON)
    if device is not None:
        from mole_cli.runtime import check_device

        check_device(device)


def check_only_given(ctx: typer.Context, option: str, allowed: set[str]) -> None:
    """With ``--{option}``, refuse any other option given on the command line but ``allowed``."""
    def on_command_line(name: str) -> bool:
        source = ctx.get_parameter_source(name)
        return getattr(source, "name", "") == "COMMANDLINE"

    given = sorted(name for name in ctx.params if name not in allowed and on_command_line(name))
    if given:
        flags = ", ".join("--" + name.replace("_", "-") for name in given)
        raise MoleError(f"--{option} takes every setting from its file; drop {flags}")


def split_schedules(text: str) -> list[str]:
    """`--schedules`: names separated by commas, or by semicolons when custom strings hold commas."""
    sep = ";" if ";" in text else ","
    names = [s.strip() for s in text.split(sep)]
    if not text.strip() or any(not s for s in names):
        raise MoleError(f"--schedules needs a list like alternate500,sign-negative; got {text!r}")
    if len(set(names)) != len(names):
        raise MoleError(f"--schedules lists a schedule twice: {text!r}")
    return names


def split_methods(text: str) -> list[str]:
    """`--methods`: registered method names separated by commas, each once."""
    from mole_cli.online.methods import METHODS

    names = [m.strip() for m in text.split(",")]
    if not text.strip() or any(not m for m in names):
        raise MoleError(f"--methods needs a list like mole,kshot; got {text!r}")
    for m in names:
        if m not in METHODS:
            raise unknown_choice("method", m, list(METHODS))
    if len(set(names)) != len(names):
        raise MoleError(f"--methods lists a method twice: {text!r}")
    return names


#: Seeds are stored in Parquet's int64 columns (a comparison's results table), so they must fit one.
MAX_SEED = 2**63 - 1


def check_seed(seed: int) -> None:
    if not 0 <= seed <= MAX_SEED:
        raise MoleError(f"--seed must be a non-negative integer of at most {MAX_SEED:,} (2**63 - 1), got {seed}")


# Options shared by several commands.
EnvOpt = Annotated[str, typer.Option("--env", help="Robot: cheetah, crawler or point (the analytic task).")]
FamilyOpt = Annotated[str, typer.Option("--family", help="Perturbation family (cheetah: malfunction, slopes; crawler: cripple; point: switch).")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Random seed; the same seed gives the same numbers.")]
PresetOpt = Annotated[str, typer.Option("--preset", help="Hyperparameter preset: default (laptop), full (paper sizes, settings that work here), paper (the paper's table), test.")]
HeightsOpt = Annotated[Optional[Literal[HEIGHT_REFERENCES]], typer.Option("--heights", help="What the observed heights (rootz, com_z) are measured from: world (the paper's) or ground (the ground under the torso; the same on flat ground) \\[default: a terrain trial ground, other trials and preset paper the model's (the shipped ones: world); meta-train world].")]
TrainSetOpt = Annotated[Optional[str], typer.Option("--train-set", help="The family's training distribution: paper (its own, the default), or for slopes: steep (ramps up to the test terrains' steepest, ~17°).")]
ScoreOpt = Annotated[Optional[Literal[SCORES]], typer.Option("--score", help="What the planner maximises: shaped (reward minus a posture/heading term) or paper (the bare reward) \\[default: the preset's].")]
CandidatesOpt = Annotated[Optional[int], typer.Option("--candidates", help="Candidate sequences per planner iteration \\[default: the planner's: rs 1000, cem 200, mppi 500, gait 333].")]
HorizonOpt = Annotated[Optional[int], typer.Option("--horizon", help=(
    "Planning horizon, control steps \\[default: 10, the paper's; trials of the cheetah under the "
    f"working presets: {working_horizon('cheetah')}]."))]
PlannerOpt = Annotated[Optional[Literal[PLANNERS]], typer.Option("--planner", help="MPC optimiser: rs (the paper's random shooting), cem or mppi over raw actions, or gait (CEM over the robot's gait parameters; crawler), each at the paper's budget of 1000 x 10 model steps \\[default: the preset's].")]
DeviceOpt = Annotated[str, typer.Option("--device", help="Torch device: cpu (default) or cuda.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite a finished run in the output directory.")]
PrecisionOpt = Annotated[Literal[("auto", *PRECISIONS)], typer.Option("--precision", help="Planner precision: fp32, bf16, or auto (bf16 where the CPU has a native bf16 matmul, fp32 elsewhere; the run's config records the choice).")]
OnlineStepsOpt = Annotated[Optional[int], typer.Option("--online-steps", help="SGD steps per time step of k-shot (each time from the prior), continued and mbrl-online (paper: 1).")]
OnlineOptimizerOpt = Annotated[Optional[str], typer.Option("--online-optimizer", help=f"Optimiser of the online steps that carry parameters forward (continued, mbrl-online, MOLe's M step): sgd (the paper's, step size --lr) or adam / adam:LR (Adam at learning rate LR, default {ADAM_LR}; k-shot and MOLe's proposal keep the meta-trained SGD step) \\[default: {PAPER_OPTIMIZER}].")]
OnlineAnchorOpt = Annotated[Optional[float], typer.Option("--online-anchor", help="Start each online step that carries parameters forward (continued, mbrl-online, MOLe's M step, scaled there by the component's posterior) this fraction of the way back to the parameters it started from: 0 the paper's, 1 a step from them every time, as k-shot takes from the prior; --mixture anchor=R sets MOLe's alone \\[default: 0].")]
MaxGradNormOpt = Annotated[Optional[float], typer.Option("--max-grad-norm", help="Clip the gradient's L2 norm of every online step (k-shot, continued, the plain model's online step, MOLe's M step and proposal) to this; 0: no clipping, the paper's plain step \\[default: the preset's: 3 for the crawler in every preset but paper, else none].")]
AdaptOpt = Annotated[Optional[Literal[ADAPT]], typer.Option("--adapt", help="What online steps adapt: network (the paper's: every weight), gains (a per-actuator gain on the action, the network kept) or both \\[default: network].")]
GainLrOpt = Annotated[Optional[float], typer.Option("--gain-lr", help=f"Step size of the actuator gains' online step, with --adapt gains or both \\[default: {GAIN_LR}].")]
ThreadsOpt = Annotated[Optional[int], typer.Option("--threads", help="Torch threads \\[default: MOLE_THREADS, else every core (at most 8) on an idle machine, 1 when other processes keep the cores busy].")]


def use_threads(threads: int | None) -> None:
    """Validate ``--threads`` and fix this process's torch threads (before any stage sets its own)."""
    check_threads(threads)
    from mole_cli.runtime import configure_cpu

    configure_cpu(threads)


def usage_line(message: str) -> str:
    """A usage error in the project's wording: a bad choice reads as every other unknown choice."""
    import re

    choice = re.fullmatch(r"Invalid value for '--([\w-]+)': (?:Value error, )?'(.*)' is not one of (.+)\.", message)
    if choice is None:
        return message
    name, value, options = choice.groups()
    return str(unknown_choice(name, value, re.findall(r"'([^']*)'", options)))

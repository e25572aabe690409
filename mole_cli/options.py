"""Checks of command-line values, run before a stage starts, so a bad value is one line and exit
code 2 with nothing written."""

from __future__ import annotations

from mole_cli.errors import MoleError, unknown_choice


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


def check_steps(value: int | None) -> None:
    """A positive step count no longer than the longest trial (``tasks.schedule.MAX_STEPS``)."""
    from tasks.schedule import MAX_STEPS

    check_positive("steps", value)
    if value is not None and value > MAX_STEPS:
        raise MoleError(f"--steps {value} is too long; at most {MAX_STEPS:,}")


def check_lr(name: str, value: float | None, zero_ok: bool = False) -> None:
    import math

    if value is not None and not (math.isfinite(value) and (value > 0 or (zero_ok and value == 0))):
        raise MoleError(f"--{name} must be a finite number {'>=' if zero_ok else '>'} 0, got {value}")


def check_planner(planner: str | None) -> None:
    from mole_cli.planning.planner import PLANNERS

    if planner is not None and planner not in PLANNERS:
        raise unknown_choice("planner", planner, list(PLANNERS))


def check_score(score: str | None) -> None:
    if score is not None:
        from tasks.base import check_score

        check_score(score)


def check_seed(seed: int) -> None:
    if seed < 0:
        raise MoleError(f"--seed must be a non-negative integer, got {seed}")

"""`mole info DIR`: what a run folder holds — a trial, a meta-train run or a compare sweep — how
far it got, and whether each of its files is whole.

The folder's kind is read from the file only that kind writes (a trial's ``config.json``, a
meta-train run's ``state.json``, a sweep's ``compare.json``). A run is whole when it finished
(a trial's ``summary.json``; every iteration of a meta-train run; every planned trial of a sweep)
and each file it holds passes ``describe``; an interrupted run resumes with the same command.
"""

from __future__ import annotations

import json
from pathlib import Path

from mole_cli.errors import MoleError
from mole_cli.io.artefacts import (
    COMPARE_CONFIG_NAME,
    CONFIG_NAME,
    MCAP_NAME,
    RESULTS_NAME,
    STEPS_NAME,
    SUMMARY_NAME,
    TRIALS_DIR,
)
from mole_cli.io.inspect import Description, describe

#: Each run kind: the file that marks it, and the data files ``describe`` checks.
RUN_KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "trial": (CONFIG_NAME, (MCAP_NAME, STEPS_NAME)),
    "meta-train": ("state.json", ("prior.safetensors", "mbrl.safetensors", "training_log.parquet")),
    "compare": (COMPARE_CONFIG_NAME, (RESULTS_NAME,)),
}


def run_kind(folder: Path) -> str | None:
    """The kind of run ``folder`` holds, or None."""
    return next((kind for kind, (marker, _) in RUN_KINDS.items() if (folder / marker).is_file()), None)


def _read_json(path: Path, d: Description) -> dict | None:
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        d.fail(f"{path.name} unreadable: {type(err).__name__}: {err}")
        return None
    if not isinstance(value, dict):
        d.fail(f"{path.name} is not a JSON object")
        return None
    return value


def _trial(folder: Path, d: Description) -> None:
    config = _read_json(folder / CONFIG_NAME, d) or {}
    for key in ("env", "family", "schedule", "method", "seed", "steps", "preset", "precision"):
        if key in config:
            d.add(key, config[key])
    if not (folder / SUMMARY_NAME).is_file():
        d.fail(f"unfinished: no {SUMMARY_NAME} (rerun with `mole trial --config {folder}` and --force)")
        return
    summary = _read_json(folder / SUMMARY_NAME, d) or {}
    if "return" in summary:  # null where the return was not finite
        ret = summary["return"]
        d.add("return", f"{ret:.1f}" if isinstance(ret, (int, float)) else ret)
    if "n_components" in summary:
        d.add("components", summary["n_components"])
    if isinstance(summary.get("wall_s"), (int, float)):
        d.add("wall time", f"{summary['wall_s']:.1f} s")


def _meta_train(folder: Path, d: Description) -> None:
    state = _read_json(folder / "state.json", d) or {}
    config = state.get("config") if isinstance(state.get("config"), dict) else {}
    for key in ("env", "family", "preset", "seed"):
        if key in config:
            d.add(key, config[key])
    done, planned = state.get("completed_iterations"), config.get("iterations")
    d.add("iterations", f"{done} of {planned}")
    if "selected_iteration" in state:
        d.add("selected prior", f"iteration {state['selected_iteration']}")
    if not (isinstance(done, int) and isinstance(planned, int)) or done < planned:
        d.fail(f"unfinished: {done} of {planned} iterations (the same `mole meta-train` command resumes it)")


def _compare(folder: Path, d: Description) -> None:
    sweep = _read_json(folder / COMPARE_CONFIG_NAME, d) or {}
    for key in ("env", "schedules", "methods", "seeds", "steps", "preset", "precision"):
        if sweep.get(key) is not None:
            d.add(key, sweep[key])
    trials = [p for p in sorted((folder / TRIALS_DIR).glob("*")) if p.is_dir()]
    finished = sum((p / SUMMARY_NAME).is_file() for p in trials)
    planned = _planned(sweep)
    total = max(planned or 0, len(trials))  # a sweep killed early has not made every trial's folder
    d.add("trials finished", f"{finished} of {total}" + ("" if planned else " trial folders"))
    if finished < total or not total:
        d.fail(f"unfinished: {finished} of {total} trials (`mole compare --config {folder}` resumes it)")


def _planned(sweep: dict) -> int | None:
    """methods x schedules x seeds of a sweep's recorded arguments, or None where they do not say."""
    from mole_cli.options import split_methods, split_schedules

    methods, schedules, seeds = sweep.get("methods"), sweep.get("schedules"), sweep.get("seeds")
    if not (isinstance(methods, str) and isinstance(schedules, str) and isinstance(seeds, int)):
        return None
    try:
        return len(split_methods(methods)) * len(split_schedules(schedules)) * seeds
    except MoleError:
        return None


_DESCRIBE = {"trial": _trial, "meta-train": _meta_train, "compare": _compare}


def describe_run(folder: Path | str) -> Description:
    """Describe a run folder; ``ok`` is False when the run is unfinished or a file is not whole.

    Raises MoleError when ``folder`` is not a run folder."""
    folder = Path(folder)
    kind = run_kind(folder)
    if kind is None:
        markers = ", ".join(f"a {k}'s {m}" for k, (m, _) in RUN_KINDS.items())
        raise MoleError(f"cannot describe {folder}: not a mole run folder (none of {markers}); give one of its "
                        "files (supported kinds: .mcap, .parquet, .safetensors)")
    d = Description(path=folder, kind=f"{kind} run")
    d.add("folder", folder)
    _DESCRIBE[kind](folder, d)
    for name in RUN_KINDS[kind][1]:
        path = folder / name
        if not path.is_file():
            if d.ok or kind != "compare":  # an unfinished sweep may not have its table yet
                d.fail(f"{name} is missing")
            continue
        sub = describe(path)
        d.add(name, f"whole, {path.stat().st_size:,} bytes" if sub.ok else f"NOT WHOLE: {sub.get('problem')}")
        if not sub.ok:
            d.ok = False
    return d

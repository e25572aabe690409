"""Test performance against the amount of meta-training data (paper appendix, "Test-time
Performance vs Training Data").

Input: several `mole compare` results, each run with the prior of one meta-training iteration
(its `checkpoints/iterNN-prior.safetensors`). Each trial's prior is looked up through its
`summary.json` and the model file's metadata, so the x axis (transitions the prior was trained
on) comes from the files, not from directory names.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import pandas as pd

from mole_cli.errors import MoleError
from mole_cli.report.figure import Plot, new_figure, read_parquet, save_figure
from mole_cli.report.plots import panel_grid
from mole_cli.report.style import method_colour, method_label, ordered_methods


def _prior_path(summary_path: Path) -> str:
    """The prior a trial used, from its summary.json."""
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        raise MoleError(f"trial summary {summary_path} is missing or not JSON; rerun its compare") from None
    cfg = summary.get("config", {})
    cfg = json.loads(cfg) if isinstance(cfg, str) else cfg
    return str(cfg.get("prior", ""))


@lru_cache(maxsize=None)  # every seed and method of a compare shares one prior: read it once
def _prior_iteration(prior: str) -> tuple[int, int]:
    """(iteration, transitions trained on) of a meta-train checkpoint, from its metadata."""
    from mole_cli.io.checkpoint import load_model

    _, _, meta = load_model(Path(prior))
    if "iteration" not in meta or "training_config" not in meta:
        raise MoleError(f"model file {prior} has no meta-train iteration in its metadata (not a meta-train checkpoint)")
    iteration = int(meta["iteration"])
    return iteration, transitions_trained_on(json.loads(meta["training_config"]), iteration)


def transitions_trained_on(training_config: dict, iteration: int) -> int:
    """Transitions a prior of ``iteration`` was trained on: iteration 0's random-action data
    (``random_steps``, or one iteration's worth when unset) plus one iteration's per later one."""
    steps = int(training_config["steps_per_iteration"])
    return int(training_config.get("random_steps") or steps) + iteration * steps


def data_amount_points(results: Sequence[Path]) -> pd.DataFrame:
    """One row per trial: schedule, method, seed, return, and its prior's iteration and transitions."""
    seen: set[Path] = set()
    for path in map(Path, results):
        if path.resolve() in seen:  # its trials would count twice in every mean
            raise MoleError(f"results file {path} is given twice; give each checkpoint's results.parquet once")
        seen.add(path.resolve())
    rows = []
    for path in map(Path, results):
        df = read_parquet(path, "results file", ("schedule", "method", "seed", "return", "run_dir"))
        for rec in df.to_dict("records"):
            iteration, transitions = _prior_iteration(_prior_path(path.parent / rec["run_dir"] / "summary.json"))
            rows.append(dict(schedule=rec["schedule"], method=rec["method"], seed=int(rec["seed"]),
                             ret=float(rec["return"]), iteration=iteration, transitions=transitions))
    if not rows:
        raise MoleError("the results files hold no trials")
    return pd.DataFrame(rows)


def data_amount_figure(points: pd.DataFrame) -> Plot:
    """Mean return ± std over seeds against meta-training transitions, a line per method and a
    panel per schedule. Artists: "lines" (gid "schedule|method")."""
    schedules = list(dict.fromkeys(points["schedule"]))
    cols = min(len(schedules), 3)
    fig = new_figure(max(4.8, 4.2 * cols), 3.4 * -(-len(schedules) // cols))
    lines = []
    for ax, schedule in zip(panel_grid(fig, len(schedules)), schedules):
        sub = points[points["schedule"] == schedule]
        for method in ordered_methods(sub["method"]):
            g = sub[sub["method"] == method].groupby("transitions")["ret"]
            x = g.mean().index.to_numpy()
            mean, std = g.mean().to_numpy(), g.std(ddof=1).fillna(0.0).to_numpy()
            (line,) = ax.plot(x, mean, marker="o", color=method_colour(method), label=method_label(method))
            ax.fill_between(x, mean - std, mean + std, color=method_colour(method), alpha=0.15, linewidth=0)
            line.set_gid(f"{schedule}|{method}")
            lines.append(line)
        seeds = sub.groupby(["method", "transitions"]).size()
        span = f"{seeds.min()}" if seeds.min() == seeds.max() else f"{seeds.min()}-{seeds.max()}"
        ax.set_title(f"{schedule}\nmean ± std over {span} seeds", fontsize=10)
        ax.set_xlabel("meta-training transitions (prior of iteration 1, 2, ...)")
        ax.set_ylabel("test return (sum of rewards)")
        ax.axhline(0.0, color="#666666", linewidth=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    return Plot(fig, {"lines": lines})


def plot_data_amount(results: Sequence[Path], out: Path, pdf: bool = False, overwrite: bool = True) -> Path:
    """The figure of several compare results (one per checkpoint) written to ``out``."""
    if not results:
        raise MoleError("give at least one results.parquet (one per meta-training checkpoint)")
    plot = data_amount_figure(data_amount_points(results))
    return save_figure(plot.figure, Path(out), pdf, overwrite)

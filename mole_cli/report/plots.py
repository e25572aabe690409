"""`mole plot`: the paper's figures from run artefacts (docs/FORMATS.md; paper Fig. 5-11).

- `plot_posteriors`  latent-task posterior of one trial (in :mod:`mole_cli.report.posteriors`)
- `plot_returns`     mean return +- std over seeds per method, a panel per schedule (Fig. 5, 7, 10)
- `plot_cumulative`  cumulative reward over time per method, a panel per schedule (Fig. 11 right)
- `plot_training`    validation loss before / after one adapt step per meta-training iteration

Each figure is built by a `*_figure` function that returns a `Plot`: the matplotlib Figure and
its named artists (areas, bars, lines), so tests and callers can check what was drawn without
reading pixels. The `plot_*` functions read files, build, and write a PNG (and a PDF beside it).
Figures use matplotlib's object API on the Agg canvas: no pyplot, no global backend switch, so a
headless machine and a Jupyter session that imports this module both work.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from mole_cli.errors import MoleError
from mole_cli.report.figure import (
    MIN_LABEL_FRACTION,
    Plot,
    new_figure,
    one_line,
    read_parquet,
    runs_of,
    save_figure,
)
from mole_cli.report.style import (
    method_colour,
    method_label,
    ordered_methods,
)


def _panel_keys(df: pd.DataFrame) -> pd.Series:
    """Panel name per row: the schedule, prefixed by the env when the results span several envs."""
    if "env" in df.columns and df["env"].nunique() > 1:
        return df["env"].astype(str) + " / " + df["schedule"].astype(str)
    return df["schedule"].astype(str)


def panel_grid(fig: Figure, n: int, max_cols: int = 3, sharey: bool = False) -> list[Any]:
    cols = min(n, max_cols)
    rows = math.ceil(n / cols)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False, sharey=sharey)).ravel()
    for extra in axes[n:]:
        extra.set_visible(False)
    return list(axes[:n])


def _seed_note(counts: Iterable[int]) -> str:
    counts = list(counts)
    lo, hi = min(counts), max(counts)
    span = f"{lo}" if lo == hi else f"{lo}-{hi}"
    return f"n = {span} seed{'s' if hi != 1 else ''}"


def returns_figure(results: pd.DataFrame) -> Plot:
    """Bars of mean return per method, error bars one std over seeds, one panel per schedule.

    Artists: "bars" (one Rectangle per panel x method, gid "panel|method"), "seeds" (the dots).
    """
    df = results.assign(panel=_panel_keys(results), ret=pd.to_numeric(results["return"], errors="coerce"))
    df = df[np.isfinite(df["ret"])]
    panels = list(dict.fromkeys(df["panel"]))
    cols = min(len(panels), 3)
    fig = new_figure(max(4.2, 3.6 * cols), 3.4 * math.ceil(len(panels) / cols))
    bars, dots = [], []
    for ax, panel in zip(panel_grid(fig, len(panels)), panels):
        sub = df[df["panel"] == panel]
        methods = ordered_methods(sub["method"])
        values = [sub.loc[sub["method"] == m, "ret"].to_numpy() for m in methods]
        means = [v.mean() for v in values]
        stds = [v.std(ddof=1) if len(v) > 1 else 0.0 for v in values]
        colours = [method_colour(m) for m in methods]
        drawn = ax.bar(range(len(methods)), means, yerr=stds, color=colours, capsize=4,
                       error_kw={"elinewidth": 1.0, "ecolor": "#333333"}, width=0.7)
        for rect, m in zip(drawn.patches, methods):
            rect.set_gid(f"{panel}|{m}")
            bars.append(rect)
        for i, v in enumerate(values):  # every seed as a dot: the spread a bar and whisker hide
            jitter = np.linspace(-0.15, 0.15, len(v)) if len(v) > 1 else np.zeros(1)
            dots.append(ax.scatter(i + jitter, v, s=9, color="black", alpha=0.6, zorder=3, linewidths=0))
        names = [method_label(m) for m in methods]
        if len({len(v) for v in values}) > 1:  # uneven seed counts: give each bar its own n
            names = [f"{name} (n={len(v)})" for name, v in zip(names, values)]
        ax.set_xticks(range(len(methods)), names,
                      rotation=25 if len(methods) > 3 else 0, ha="right" if len(methods) > 3 else "center")
        ax.axhline(0.0, color="#666666", linewidth=0.8)
        ax.set_ylabel("return (sum of rewards)")
        ax.set_title(f"{panel}\n{_seed_note(len(v) for v in values)}, bars: mean ± std", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    return Plot(fig, {"bars": bars, "seeds": dots})


def plot_returns(results_parquet: Path, out: Path | None = None, pdf: bool = False, overwrite: bool = True) -> Path:
    """Returns figure of a `mole compare` results.parquet; default output `figures/returns.png` beside it."""
    results_parquet = Path(results_parquet)
    df = read_parquet(results_parquet, "results file", ("schedule", "method", "seed", "return"))
    if df.empty:
        raise MoleError(f"results file {results_parquet} has no rows")
    plot = returns_figure(df)
    return save_figure(plot.figure, out or results_parquet.parent / "figures" / "returns.png", pdf, overwrite)


# --- cumulative reward (Fig. 11 right) ----------------------------------------------------------

@dataclass(frozen=True)
class TrialCurve:
    """Cumulative reward of one finished trial. Shapes: t, cum_reward, segment (T,); task: T labels."""

    panel: str
    method: str
    seed: int
    t: np.ndarray
    cum_reward: np.ndarray
    segment: np.ndarray
    task: list[str]


def load_trial_curves(directory: Path) -> list[TrialCurve]:
    """Every finished trial below `directory` (a folder with summary.json and steps.parquet)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise MoleError(f"trial directory not found: {directory}")
    curves = trial_curves([p.parent for p in sorted(directory.rglob("summary.json"))])
    if not curves:
        raise MoleError(f"no finished trials (summary.json with steps.parquet) under {directory}")
    return curves


def trial_curves(run_dirs: Sequence[Path]) -> list[TrialCurve]:
    """The finished trials among `run_dirs`; folders without summary.json and steps.parquet are left out."""
    found = []
    for run_dir in run_dirs:
        summary_path, steps_path = Path(run_dir) / "summary.json", Path(run_dir) / "steps.parquet"
        if not (summary_path.is_file() and steps_path.is_file()):
            continue  # an unfinished or foreign folder
        try:
            summary = json.loads(summary_path.read_text())
            method, schedule = str(summary["method"]), str(summary["schedule"])
            env, seed = str(summary.get("env", "")), int(summary.get("seed", 0))
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise MoleError(f"cannot read run summary {summary_path}: {one_line(err)}") from None
        steps = read_parquet(steps_path, "steps file", ("t", "cum_reward", "segment", "task"))
        found.append((env, schedule, method, seed, steps))
    several_envs = len({f[0] for f in found}) > 1
    return [TrialCurve(panel=f"{env} / {schedule}" if several_envs else schedule, method=method, seed=seed,
                       t=steps["t"].to_numpy(), cum_reward=steps["cum_reward"].to_numpy(dtype=np.float64),
                       segment=steps["segment"].to_numpy(), task=steps["task"].astype(str).tolist())
            for env, schedule, method, seed, steps in found]


def _end_labels(ax: Any, ends: list[tuple[float, float, str, str]], min_gap: float = 0.06) -> None:
    """Name each line at its right end, nudging labels apart (min_gap: fraction of the y range)."""
    lo, hi = ax.get_ylim()
    gap = min_gap * (hi - lo)
    placed: list[float] = []
    for x, y, text, colour in sorted(ends, key=lambda e: e[1]):
        y = max(y, placed[-1] + gap) if placed else y
        placed.append(y)
        ax.annotate(text, (x, y), xytext=(4, 0), textcoords="offset points", va="center",
                    fontsize=8, color=colour, annotation_clip=False)


def cumulative_figure(curves: Sequence[TrialCurve]) -> Plot:
    """Mean cumulative reward over seeds per method (band: min to max), one panel per schedule.

    Artists: "lines" (one Line2D per panel x method, gid "panel|method"), "bands", "boundaries"
    (a dotted vertical line where the schedule segment changes).
    """
    panels = list(dict.fromkeys(c.panel for c in curves))
    cols = min(len(panels), 2)
    fig = new_figure(6.2 * cols, 3.8 * math.ceil(len(panels) / cols))
    lines, bands, boundaries = [], [], []
    for ax, panel in zip(panel_grid(fig, len(panels), max_cols=2), panels):
        mine = [c for c in curves if c.panel == panel]
        ends, counts = [], []
        for method in ordered_methods(c.method for c in mine):
            runs = [c for c in mine if c.method == method]
            table = pd.concat([pd.Series(c.cum_reward, index=c.t) for c in runs], axis=1)  # t x seed
            colour, t = method_colour(method), table.index.to_numpy()
            mean = table.mean(axis=1).to_numpy()
            bands.append(ax.fill_between(t, table.min(axis=1), table.max(axis=1), color=colour,
                                         alpha=0.18, linewidth=0))
            (line,) = ax.plot(t, mean, color=colour, linewidth=1.6, label=method_label(method))
            line.set_gid(f"{panel}|{method}")
            lines.append(line)
            ends.append((float(t[-1]), float(mean[-1]), method_label(method), colour, len(runs)))
            counts.append(len(runs))
        reference = max(mine, key=lambda c: len(c.t))  # the schedule is the same for every run
        for first, end, _ in runs_of(reference.segment.tolist()):
            x0 = float(reference.t[first])
            if first > 0:
                boundaries.append(ax.axvline(x0, color="#555555", linestyle=":", linewidth=1.0))
            x1 = float(reference.t[end - 1])
            if x1 - x0 >= MIN_LABEL_FRACTION * (reference.t[-1] - reference.t[0]):
                ax.text((x0 + x1) / 2, 1.0, reference.task[first], transform=ax.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=7, color="#555555")
        ax.set_xlim(float(reference.t[0]), float(reference.t[-1]))
        ax.set_xlabel("control step")
        ax.set_ylabel("cumulative reward")
        ax.set_title(f"{panel}\n{_seed_note(counts)}: mean, band min to max", fontsize=10, pad=14)
        ax.grid(alpha=0.3)
        uneven = len(set(counts)) > 1  # then say which method has how many seeds
        _end_labels(ax, [(x, y, f"{name} (n={k})" if uneven else name, c) for x, y, name, c, k in ends])
    return Plot(fig, {"lines": lines, "bands": bands, "boundaries": boundaries})


def plot_cumulative(directory: Path, out: Path | None = None, pdf: bool = False, overwrite: bool = True) -> Path:
    """Cumulative-reward figure of the trials below `directory`; default `figures/cumulative.png` in it."""
    directory = Path(directory)
    plot = cumulative_figure(load_trial_curves(directory))
    return save_figure(plot.figure, out or directory / "figures" / "cumulative.png", pdf, overwrite)


# --- meta-training (appendix: validation loss per iteration) ------------------------------------

_MODEL_NAMES = {"prior": "MAML prior θ*", "mbrl": "plain model"}
_MODEL_COLOURS = {"prior": method_colour("mole"), "mbrl": method_colour("mbrl")}


def training_figure(log: pd.DataFrame, title: str = "meta-training") -> Plot:
    """Validation loss before and after one adapt step, per iteration, for the prior and plain model.

    Artists: "lines" (one Line2D per model x {before, after}, gid "model|pre" or "model|post").
    """
    evals = log[log["epoch"] == -1].sort_values("iteration")
    fig = new_figure(7.5, 4.6)
    ax = fig.subplots()
    lines = []
    models = [m for m in _MODEL_NAMES if m in set(evals["model"])]
    models += sorted(set(evals["model"]) - set(models))
    for model in models:
        rows = evals[evals["model"] == model]
        colour = _MODEL_COLOURS.get(model, method_colour(model))
        name = _MODEL_NAMES.get(model, model)
        for column, style, marker, what in (("val_pre", "--", "o", "before adapting"),
                                            ("val_post", "-", "s", "after 1 adapt step")):
            (line,) = ax.plot(rows["iteration"], rows[column], linestyle=style, marker=marker, color=colour,
                              markerfacecolor="white" if column == "val_pre" else colour,
                              label=f"{name}, {what}")
            line.set_gid(f"{model}|{column.removeprefix('val_')}")
            lines.append(line)
    iterations = evals["iteration"].drop_duplicates().to_numpy()
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("meta-training iteration")
    ax.set_ylabel("normalised MSE (validation, z-scored Δs)")
    ax.grid(alpha=0.3)
    sizes = evals.drop_duplicates("iteration").set_index("iteration")["data_size"]
    top = ax.secondary_xaxis("top")
    shown = iterations if len(iterations) <= 12 else iterations[:: math.ceil(len(iterations) / 12)]
    top.set_xticks(shown, [f"{int(sizes[i]):,}" for i in shown], fontsize=8)
    top.set_xlabel("training data (transitions)", fontsize=9)
    ax.set_title(title, fontsize=11)
    fig.legend(loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    return Plot(fig, {"lines": lines})


def _training_title(log_parquet: Path) -> str:
    """Env and family from the meta-train folder's state.json, when it is there."""
    try:
        config = json.loads((log_parquet.parent / "state.json").read_text())["config"]
        return f"meta-training: {config['env']} · {config['family']} · preset {config.get('preset', '?')}"
    except (OSError, ValueError, KeyError, TypeError):
        return "meta-training"


def plot_training(log_parquet: Path, out: Path | None = None, pdf: bool = False, overwrite: bool = True) -> Path:
    """Training figure of a `mole meta-train` training_log.parquet; default `training.png` beside it."""
    log_parquet = Path(log_parquet)
    log = read_parquet(log_parquet, "training log",
                        ("iteration", "epoch", "model", "val_pre", "val_post", "data_size"))
    if not (log["epoch"] == -1).any():
        raise MoleError(f"training log {log_parquet} has no end-of-iteration evaluation rows (epoch == -1)")
    plot = training_figure(log, _training_title(log_parquet))
    return save_figure(plot.figure, out or log_parquet.parent / "training.png", pdf, overwrite)

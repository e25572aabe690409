"""`mole plot`: the paper's figures from run artefacts (DESIGN.md Sec. 4; paper Fig. 5-11).

- `plot_posteriors`  latent-task posterior of one trial as stacked areas (Fig. 6, 8, 11 left)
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

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import MaxNLocator

from mole_cli.errors import MoleError
from mole_cli.io.run_mcap import METADATA_NAME, TOPIC_POSTERIOR, TOPIC_STEP
from mole_cli.report.style import (
    SAVE_DPI,
    component_colour,
    method_colour,
    method_label,
    ordered_methods,
    task_colour,
)
from mole_cli.runtime import atomic_write_bytes

_MIN_LABEL_FRACTION = 0.07  # a segment narrower than this share of the x range gets no text label


@dataclass
class Plot:
    """A built figure and its artists by role (e.g. "areas", "bars"), for tests and callers."""

    figure: Figure
    artists: dict[str, list[Artist]] = field(default_factory=dict)


def new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")  # inches
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out: Path, pdf: bool = False) -> Path:
    """Write `fig` as a PNG at `out` (and a PDF beside it when `pdf`); returns the PNG path."""
    out = Path(out)
    if out.suffix == "":
        out = out.with_suffix(".png")
    if out.suffix.lower() != ".png":
        raise MoleError(f"figure output must be a .png file, got {out} (add --pdf for a PDF beside it)")
    formats = [("png", out)] + ([("pdf", out.with_suffix(".pdf"))] if pdf else [])
    for fmt, path in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=SAVE_DPI)
        try:
            atomic_write_bytes(path, buf.getvalue())
        except OSError as err:
            raise MoleError(f"cannot write figure {path}: {err.strerror or err}") from None
    return out


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def read_parquet(path: Path, what: str, columns: Sequence[str]) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise MoleError(f"{what} not found: {path}")
    try:
        df = pd.read_parquet(path)
    except Exception as err:  # noqa: BLE001  (pyarrow raises several types for a bad file)
        raise MoleError(f"cannot read {what} {path}: {_one_line(err)}") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise MoleError(f"{what} {path} lacks columns {missing}; it has {list(df.columns)}")
    return df


def _runs(values: Sequence[Any]) -> list[tuple[int, int, Any]]:
    """Maximal runs of equal values as (first index, end index exclusive, value)."""
    out: list[tuple[int, int, Any]] = []
    start = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            out.append((start, i, values[start]))
            start = i
    return out


# --- posteriors (Fig. 6, 8, 11 left) ------------------------------------------------------------

@dataclass(frozen=True)
class PosteriorTrace:
    """One trial's posterior over mixture components, joined with the true task, per step.

    Shapes: t, active, segment (T,); probs (T, K) with K the most components the trial had,
    zero before a component was created; task: T labels.
    """

    meta: dict[str, str]
    t: np.ndarray
    probs: np.ndarray
    active: np.ndarray
    task: list[str]
    segment: np.ndarray
    truncated: bool  # the file was cut; only the readable steps are here


def _records_seeking(fh: Any) -> tuple[dict[str, str], list[tuple[str, bytes]]]:
    from mcap.reader import make_reader

    reader = make_reader(fh)
    meta = next((dict(m.metadata) for m in reader.iter_metadata() if m.name == METADATA_NAME), {})
    topics = [TOPIC_STEP, TOPIC_POSTERIOR]
    messages = [(c.topic, m.data) for _, c, m in reader.iter_messages(topics=topics)]
    return meta, messages


def _records_streaming(fh: Any) -> tuple[dict[str, str], list[tuple[str, bytes]]]:
    """Read records in file order until the file stops making sense (a cut or corrupt chunk)."""
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    meta: dict[str, str] = {}
    topics: dict[int, str] = {}
    messages: list[tuple[str, bytes]] = []
    wanted = (TOPIC_STEP, TOPIC_POSTERIOR)
    try:
        for record in StreamReader(fh, validate_crcs=True).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                meta = dict(record.metadata)
            elif isinstance(record, Message) and topics.get(record.channel_id) in wanted:
                messages.append((topics[record.channel_id], record.data))
    except Exception:  # noqa: BLE001  (EndOfFile, short struct read, bad CRC: the rest is lost)
        pass
    return meta, messages


def read_posterior_trace(path: Path) -> PosteriorTrace:
    """The posterior and true task per step from `run.mcap`; a truncated file gives what it holds."""
    path = Path(path)
    if not path.is_file():
        raise MoleError(f"run file not found: {path}")
    truncated = False
    try:
        with open(path, "rb") as fh:
            meta, messages = _records_seeking(fh)
    except OSError as err:
        raise MoleError(f"cannot read run file {path}: {err.strerror or err}") from None
    except Exception:  # noqa: BLE001  (no footer or summary: a killed trial; read it in order)
        truncated = True
        with open(path, "rb") as fh:
            meta, messages = _records_streaming(fh)
    steps: dict[int, dict[str, Any]] = {}
    posts: dict[int, dict[str, Any]] = {}
    try:
        for topic, data in messages:
            msg = json.loads(data)
            (steps if topic == TOPIC_STEP else posts)[int(msg["t"])] = msg
    except (ValueError, KeyError, TypeError) as err:
        raise MoleError(f"run file {path} has a malformed message: {_one_line(err)}") from None
    ts = sorted(steps.keys() & posts.keys())  # a cut may leave one topic's last step unpaired
    if not ts:
        raise MoleError(f"run file {path} holds no readable steps (is it a mole run.mcap?)")
    width = max(len(posts[t]["probs"]) for t in ts)
    probs = np.zeros((len(ts), width))
    for row, t in enumerate(ts):
        p = np.array([np.nan if v is None else v for v in posts[t]["probs"]], dtype=np.float64)
        probs[row, : len(p)] = np.nan_to_num(p, nan=0.0)
    return PosteriorTrace(meta=meta, t=np.array(ts), probs=probs,
                          active=np.array([int(posts[t]["active"]) for t in ts]),
                          task=[str(steps[t]["task"]) for t in ts],
                          segment=np.array([int(steps[t]["segment"]) for t in ts]), truncated=truncated)


def _run_title(meta: dict[str, str]) -> str:
    parts = [meta.get("env", "?"), meta.get("family", "?"), f"schedule {meta.get('schedule', '?')}",
             meta.get("method", "?"), f"seed {meta.get('seed', '?')}"]
    return " · ".join(parts)


def posterior_figure(trace: PosteriorTrace) -> Plot:
    """Stacked posterior areas over time under a ribbon of the true task and the planning component.

    Artists: "areas" (one PolyCollection per component), "segments" (one Rectangle per schedule
    segment), "active" (one bar collection per component that was planned with), "boundaries"
    (dotted lines where the segment changes).
    """
    fig = new_figure(11.0, 5.0)
    grid = fig.add_gridspec(2, 1, height_ratios=[1, 5])
    ribbon = fig.add_subplot(grid[0])
    ax = fig.add_subplot(grid[1], sharex=ribbon)
    t, n = trace.t, trace.probs.shape[1]
    x_end = float(t[-1] + 1)  # the last step covers [t, t+1)
    created = [int(t[np.argmax(trace.probs[:, i] > 0)]) for i in range(n)]
    # Each step's posterior holds over [t, t+1): draw it as a step function.
    xs = np.repeat(np.append(t, x_end), 2)[1:-1]
    ys = np.repeat(trace.probs, 2, axis=0)
    areas = ax.stackplot(xs, ys.T, colors=[component_colour(i) for i in range(n)], linewidth=0,
                         labels=[f"component {i} (from step {created[i]})" for i in range(n)])
    segments, active = _draw_ribbon(ribbon, trace, x_end)
    boundaries = [ax.axvline(box.get_x(), color="black", linestyle=":", linewidth=1.0)
                  for box in segments[1:]]
    ax.set_xlim(float(t[0]), x_end)
    ax.set_ylim(0, 1)
    ax.set_xlabel("control step")
    ax.set_ylabel("posterior P(task | recent data)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False,
              ncol=1 if n <= 12 else 2, title="mixture component", title_fontsize=8)
    dt = _float_or_none(trace.meta.get("dt"))
    if dt is not None and dt > 0:
        top = ribbon.secondary_xaxis("top", functions=(lambda s: s * dt, lambda sec: sec / dt))
        top.set_xlabel(f"time (s; dt = {dt:g} s per step)", fontsize=9)
    title = _run_title(trace.meta)
    if trace.truncated:
        title += f"  [file truncated: {len(t)} readable steps]"
    fig.suptitle(title, fontsize=11)
    return Plot(fig, {"areas": list(areas), "segments": segments, "active": active,
                      "boundaries": boundaries})


def _draw_ribbon(ribbon: Any, trace: PosteriorTrace, x_end: float) -> tuple[list[Rectangle], list[Artist]]:
    """Top row: a tinted box per schedule segment (true task); bottom row: the planning component."""
    t = trace.t
    starts = np.append(t, x_end)  # starts[i + 1] ends step i's interval
    tasks = list(dict.fromkeys(trace.task))
    segments = []
    for first, end, _ in _runs(list(zip(trace.segment.tolist(), trace.task))):
        x0, x1, task = float(t[first]), float(starts[end]), trace.task[first]
        box = Rectangle((x0, 1.0), x1 - x0, 1.0, facecolor=task_colour(tasks.index(task)),
                        edgecolor="white", linewidth=1.0)
        ribbon.add_patch(box)
        segments.append(box)
        if (x1 - x0) >= _MIN_LABEL_FRACTION * (x_end - t[0]):
            ribbon.text((x0 + x1) / 2, 1.5, task, ha="center", va="center", fontsize=8, clip_on=True)
    runs = _runs(trace.active.tolist())
    active = []
    for i in sorted(set(trace.active.tolist())):
        spans = [(float(t[a]), float(starts[b] - t[a])) for a, b, v in runs if v == i]
        active.append(ribbon.broken_barh(spans, (0.1, 0.8), facecolors=component_colour(i)))
    ribbon.set_ylim(0, 2)
    ribbon.set_yticks([0.5, 1.5], ["planning", "true task"])
    ribbon.tick_params(axis="x", labelbottom=False, length=0)
    ribbon.tick_params(axis="y", length=0)
    for side in ribbon.spines.values():
        side.set_visible(False)
    ribbon.legend(handles=[Patch(facecolor=task_colour(i), label=k) for i, k in enumerate(tasks)],
                  title="true task", loc="upper left", bbox_to_anchor=(1.01, 1.15), fontsize=8,
                  title_fontsize=8, frameon=False)
    return segments, active


def _float_or_none(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else None
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) else None


def plot_posteriors(run_mcap: Path, out: Path | None = None, pdf: bool = False) -> Path:
    """Posterior figure of one trial; default output `posteriors.png` beside the run file."""
    run_mcap = Path(run_mcap)
    plot = posterior_figure(read_posterior_trace(run_mcap))
    return save_figure(plot.figure, out or run_mcap.parent / "posteriors.png", pdf)


# --- returns (Fig. 5, 7, 10) --------------------------------------------------------------------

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


def plot_returns(results_parquet: Path, out: Path | None = None, pdf: bool = False) -> Path:
    """Returns figure of a `mole compare` results.parquet; default output `figures/returns.png` beside it."""
    results_parquet = Path(results_parquet)
    df = read_parquet(results_parquet, "results file", ("schedule", "method", "seed", "return"))
    if df.empty:
        raise MoleError(f"results file {results_parquet} has no rows")
    plot = returns_figure(df)
    return save_figure(plot.figure, out or results_parquet.parent / "figures" / "returns.png", pdf)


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
            raise MoleError(f"cannot read run summary {summary_path}: {_one_line(err)}") from None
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
        for first, end, _ in _runs(reference.segment.tolist()):
            x0 = float(reference.t[first])
            if first > 0:
                boundaries.append(ax.axvline(x0, color="#555555", linestyle=":", linewidth=1.0))
            x1 = float(reference.t[end - 1])
            if x1 - x0 >= _MIN_LABEL_FRACTION * (reference.t[-1] - reference.t[0]):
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


def plot_cumulative(directory: Path, out: Path | None = None, pdf: bool = False) -> Path:
    """Cumulative-reward figure of the trials below `directory`; default `figures/cumulative.png` in it."""
    directory = Path(directory)
    plot = cumulative_figure(load_trial_curves(directory))
    return save_figure(plot.figure, out or directory / "figures" / "cumulative.png", pdf)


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


def plot_training(log_parquet: Path, out: Path | None = None, pdf: bool = False) -> Path:
    """Training figure of a `mole meta-train` training_log.parquet; default `training.png` beside it."""
    log_parquet = Path(log_parquet)
    log = read_parquet(log_parquet, "training log",
                        ("iteration", "epoch", "model", "val_pre", "val_post", "data_size"))
    if not (log["epoch"] == -1).any():
        raise MoleError(f"training log {log_parquet} has no end-of-iteration evaluation rows (epoch == -1)")
    plot = training_figure(log, _training_title(log_parquet))
    return save_figure(plot.figure, out or log_parquet.parent / "training.png", pdf)

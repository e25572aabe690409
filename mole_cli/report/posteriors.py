"""`mole plot posteriors`: one trial's latent-task posterior as stacked areas over time, with
the true task and the active component as ribbons (paper Fig. 6, 8, 11 left), read from run.mcap."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.patches import Patch, Rectangle

from mole_cli.errors import MoleError
from mole_cli.io.run_mcap import METADATA_NAME, TOPIC_POSTERIOR, TOPIC_STEP
from mole_cli.report.figure import (
    MIN_LABEL_FRACTION,
    PartialInput,
    Plot,
    new_figure,
    one_line,
    runs_of,
    save_figure,
)
from mole_cli.report.style import (
    component_colour,
    task_colour,
)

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


def _run_file(path: Path) -> Path:
    """``path`` itself, or the run.mcap inside a trial's run directory."""
    path = Path(path)
    return path / "run.mcap" if path.is_dir() and (path / "run.mcap").is_file() else path


def read_posterior_trace(path: Path) -> PosteriorTrace:
    """The posterior and true task per step from `run.mcap`; a truncated file gives what it holds."""
    path = _run_file(path)
    if not path.is_file():
        what = f"{path} is a directory without a run.mcap" if path.is_dir() else f"run file not found: {path}"
        raise MoleError(f"{what} (give a trial's run.mcap or its run directory)")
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
        raise MoleError(f"run file {path} has a malformed message: {one_line(err)}") from None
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
    for first, end, _ in runs_of(list(zip(trace.segment.tolist(), trace.task))):
        x0, x1, task = float(t[first]), float(starts[end]), trace.task[first]
        box = Rectangle((x0, 1.0), x1 - x0, 1.0, facecolor=task_colour(tasks.index(task)),
                        edgecolor="white", linewidth=1.0)
        ribbon.add_patch(box)
        segments.append(box)
        if (x1 - x0) >= MIN_LABEL_FRACTION * (x_end - t[0]):
            ribbon.text((x0 + x1) / 2, 1.5, task, ha="center", va="center", fontsize=8, clip_on=True)
    runs = runs_of(trace.active.tolist())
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


def plot_posteriors(run_mcap: Path, out: Path | None = None, pdf: bool = False, overwrite: bool = True,
                    allow_partial: bool = True) -> Path:
    """Posterior figure of one trial; default output `posteriors.png` beside the run file. A
    truncated file is plotted (its title says so) only with `allow_partial`, else `PartialInput`."""
    run_mcap = _run_file(run_mcap)
    trace = read_posterior_trace(run_mcap)
    if trace.truncated and not allow_partial:
        raise PartialInput(f"{run_mcap} is truncated ({len(trace.t)} readable steps); "
                           "pass --allow-partial to plot what it holds")
    plot = posterior_figure(trace)
    return save_figure(plot.figure, out or run_mcap.parent / "posteriors.png", pdf, overwrite)


# --- returns (Fig. 5, 7, 10) --------------------------------------------------------------------

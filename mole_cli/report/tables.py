"""A sweep's results as tables: one row per method, cells mean ± std over seeds (the summary
`mole compare` prints and writes, and the tables of the results report)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

MAX_SEGMENT_COLUMNS = 6  # more segments than this: show each task's first and last segment only


def first_flip_cell(steps: pd.Series) -> str:
    """Median first flipped step over seeds; "never" when no seed flipped, "k of n" flipped otherwise."""
    flipped = steps[steps >= 0].to_numpy()
    if len(flipped) == 0:
        return "never"
    median = f"{np.median(flipped):.0f}"
    return median if len(flipped) == len(steps) else f"{median} ({len(flipped)} of {len(steps)} flipped)"


def seeds_cell(df: pd.DataFrame) -> str:
    """Seeds per schedule x method: "5 seeds", or the range "3–5 seeds" when they differ."""
    counts = df.groupby(["schedule", "method"]).size()
    low, high = int(counts.min()), int(counts.max())
    return f"{low} seeds" if low == high else f"{low}–{high} seeds"


def mean_std(values: np.ndarray) -> str:
    if len(values) == 0:
        return "–"
    std = values.std(ddof=1) if len(values) > 1 else 0.0
    return f"{values.mean():.1f} ± {std:.1f}"


def after_first_switch(segment_returns: Sequence[float]) -> float:
    """The return from segment 1 on: what a method does once the task has changed (segment 0 is
    the same task for every method)."""
    return float(np.sum(segment_returns[1:]))


def segment_columns(tasks: Sequence[str]) -> list[tuple[str, int]]:
    """(header, segment index) pairs for the per-segment part of the summary.

    Few segments: every one. Many: the first and the last segment of each task, which is where
    forgetting (or improvement with repeated exposure) shows.
    """
    if len(tasks) <= MAX_SEGMENT_COLUMNS:
        return [(f"seg {i}: {task}", i) for i, task in enumerate(tasks)]
    cols = []
    for task in dict.fromkeys(tasks):
        where = [i for i, t in enumerate(tasks) if t == task]
        cols.append((f"{task} first (seg {where[0]})", where[0]))
        if len(where) > 1:
            cols.append((f"{task} last (seg {where[-1]})", where[-1]))
    return cols


def summary_tables(df: pd.DataFrame) -> list[tuple[str, list[str], list[list[str]]]]:
    """Per (env, schedule): (title, headers, rows), rows one per method, cells mean ± std over seeds."""
    from mole_cli.report.style import ordered_methods

    tables = []
    for (env, schedule), sub in df.groupby(["env", "schedule"], sort=False):
        seg_tasks = list(max(sub["segment_tasks"], key=lambda ts: sum(1 for t in ts if t)))
        while seg_tasks and not seg_tasks[-1]:  # segments the trials never reached (--steps cut them)
            seg_tasks.pop()
        seg_cols = segment_columns(seg_tasks)
        # Columns older results.parquet files lack (e.g. a published copy) are left out, not invented.
        extra = [c for c in ("first_flip", "final_x") if c in sub and sub[c].notna().any()]
        # Once the task has changed: where the online methods differ (segment 0 is the same task for all).
        after = ["after the first switch"] if len(seg_tasks) > 1 else []
        headers = ["method", "seeds", "return", *after, *[h for h, _ in seg_cols], "upright",
                   *[{"first_flip": "first flip (median step)", "final_x": "final x (m)"}[c] for c in extra],
                   "components", "matching acc."]
        rows = []
        for method in ordered_methods(sub["method"]):
            runs = sub[sub["method"] == method]
            seg = [np.array([r[i] for r in runs["segment_returns"] if len(r) > i]) for _, i in seg_cols]
            comps = runs["n_components"].to_numpy()
            acc = runs["matching_accuracy"].to_numpy(dtype=float)
            up = runs["upright"].to_numpy(dtype=float)
            later = [mean_std(np.array([after_first_switch(r) for r in runs["segment_returns"]]))] if after else []
            rows.append([method, str(len(runs)), mean_std(runs["return"].to_numpy()), *later, *[mean_std(s) for s in seg],
                         f"{np.nanmean(up):.2f}" if np.isfinite(up).any() else "–",
                         *[first_flip_cell(runs["first_flip"]) if c == "first_flip" else mean_std(runs[c].to_numpy(dtype=float))
                           for c in extra],
                         f"{comps.min()}–{comps.max()}" if comps.min() != comps.max() else str(comps.min()),
                         f"{np.nanmean(acc):.2f}" if method == "mole" and np.isfinite(acc).any() else "–"])
        tables.append((f"{env} / {schedule}", headers, rows))
    return tables


def summary_markdown(df: pd.DataFrame, title: str, missing: int) -> str:
    lines = [f"# {title}", "",
             "Returns are sums of per-step rewards, mean ± std over seeds (sample std). After the first switch: "
             "the return from segment 1 on. Segment columns are the return within one schedule segment. Upright: share of steps with the robot on its feet "
             "(not flipped), mean over seeds; first flip: the step the robot first was not, median over the seeds that "
             "flipped; final x: forward position at the end (m). Components: the mixture's final count (range over seeds). Matching acc.: share of steps whose planning component matches the true task under "
             "the best one-to-one task-to-component mapping (MOLe only).", ""]
    if missing:
        lines += [f"**Incomplete: {missing} trial(s) of the sweep have not finished.**", ""]
    for name, headers, rows in summary_tables(df):
        lines += [f"## {name}", "", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        lines.append("")
    lines += ["Figures: `figures/returns.png` (mean return per method), `figures/cumulative.png` "
              "(cumulative reward over the trial).", ""]
    return "\n".join(lines)


def print_summary(df: pd.DataFrame) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if not console.is_terminal:  # piped: do not squeeze the table into 80 columns
        console = Console(width=200)
    for name, headers, rows in summary_tables(df):
        table = Table(title=name)
        for i, h in enumerate(headers):
            table.add_column(h, justify="left" if i == 0 else "right")
        for r in rows:
            table.add_row(*r)
        console.print(table)

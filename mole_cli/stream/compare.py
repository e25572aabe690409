"""Every online method and river's adaptive regressors on the same streams, one table.

Peers (river, the ``stream`` extra): Adaptive Random Forest regressor, Hoeffding Adaptive Tree
regressor, each prequential (``predict_one`` then ``learn_one``) on the same examples. Plain
online SGD of the same network is the ``plain-online`` method. Per stream and method: RMSE over
the stream, RMSE within each regime segment (a recurrence is a segment whose regime appeared
before), task-matching accuracy (MOLe), examples per second.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from mole_cli.stream.run import run_stream, segments_of
from mole_cli.stream.table import StreamTable

PEERS = ("arf", "hat")


def _peer(name: str, seed: int):
    from river import forest, preprocessing, tree

    if name == "arf":
        return forest.ARFRegressor(seed=seed)
    if name == "hat":
        return preprocessing.StandardScaler() | tree.HoeffdingAdaptiveTreeRegressor(seed=seed)
    raise ValueError(name)


def run_peer(table: StreamTable, name: str, seed: int = 0) -> tuple[np.ndarray, float]:
    """Squared error per example and examples per second of a river regressor, prequential."""
    model = _peer(name, seed)
    cols = list(table.features)
    errs = np.empty(len(table))
    t0 = time.perf_counter()
    for t in range(len(table)):
        x = dict(zip(cols, table.x[t].tolist()))
        y = float(table.y[t, 0])
        errs[t] = (float(model.predict_one(x) or 0.0) - y) ** 2
        model.learn_one(x, y)
    return errs, len(table) / (time.perf_counter() - t0)


def segment_rmse(errs: np.ndarray, tasks: tuple[str, ...] | None) -> tuple[list[float], list[bool]]:
    """RMSE of each regime segment, and whether the segment is a recurrence."""
    seg = segments_of(tasks, len(errs))
    out, recur, seen = [], [], set()
    for s in range(int(seg.max()) + 1):
        rows = seg == s
        out.append(float(np.sqrt(errs[rows].mean())))
        label = tasks[int(np.argmax(rows))] if tasks else "stream"
        recur.append(label in seen)
        seen.add(label)
    return out, recur


def compare_streams(streams: list[tuple[str, StreamTable]], prior: Path, plain: Path, out: Path,
                    methods: list[str], peers: list[str], mixture: dict | None = None,
                    log=lambda s: None) -> pd.DataFrame:
    import pyarrow.parquet as pq

    rows = []
    for seed, (name, table) in enumerate(streams):
        for m in methods:
            s = run_stream(table, m, prior, plain, out / "runs" / f"{name}-{m}", mixture=mixture, name=name, seed=seed)
            errs = -pq.read_table(out / "runs" / f"{name}-{m}" / "steps.parquet", columns=["reward"])["reward"].to_numpy()
            segs, recur = segment_rmse(errs, table.tasks)
            rows.append(dict(stream=name, seed=seed, method=m, rmse=s["rmse"], segment_rmse=segs, recurrence=recur,
                             matching_accuracy=s["matching_accuracy"] if m == "mole" else None,
                             n_components=s["n_components"],
                             examples_per_s=s["examples_per_s"]))
            log(f"{name} {m}: RMSE {s['rmse']:.3f}")
        for p in peers:
            errs, speed = run_peer(table, p, seed)
            segs, recur = segment_rmse(errs, table.tasks)
            rows.append(dict(stream=name, seed=seed, method=f"river-{p}", rmse=float(np.sqrt(errs.mean())),
                             segment_rmse=segs, recurrence=recur, matching_accuracy=None, n_components=None,
                             examples_per_s=speed))
            log(f"{name} river-{p}: RMSE {rows[-1]['rmse']:.3f}")
    df = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    df.to_parquet(out / "results.parquet")
    return df


def summary_table(df: pd.DataFrame) -> str:
    """Markdown: mean ± std over streams of RMSE, of RMSE on recurrences, matching, throughput,
    and MOLe − each method's RMSE with its paired 95% interval."""
    from mole_cli.report.intervals import difference

    lines = ["| method | streams | RMSE | RMSE on recurrences | matching | examples/s | MOLe − method (95%) |",
             "|---|---|---|---|---|---|---|"]
    mole = {int(r.seed): r.rmse for r in df[df.method == "mole"].itertuples()}
    for m, sub in df.groupby("method", sort=False):
        rec = [np.mean([v for v, is_rec in zip(r.segment_rmse, r.recurrence) if is_rec]) for r in sub.itertuples()
               if any(r.recurrence)]
        match = sub["matching_accuracy"].dropna()
        gap = difference(mole, {int(r.seed): r.rmse for r in sub.itertuples()}) if m != "mole" and mole else None
        lines.append(f"| {m} | {len(sub)} | {sub.rmse.mean():.3f} ± {sub.rmse.std(ddof=1) if len(sub) > 1 else 0:.3f} | "
                     f"{np.mean(rec):.3f} | {f'{match.mean():.2f}' if len(match) else '-'} | {sub.examples_per_s.median():.0f} | "
                     f"{gap.text(3) if gap else ''} |" if rec else
                     f"| {m} | {len(sub)} | {sub.rmse.mean():.3f} | - | - | {sub.examples_per_s.median():.0f} | |")
    return "\n".join(lines)

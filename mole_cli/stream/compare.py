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

from mole_cli.learning.online_optimizer import PAPER_ANCHOR, PAPER_OPTIMIZER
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
                    log=lambda s: None, k: int | None = None, max_grad_norm: float | None = None,
                    online_optimizer: str = PAPER_OPTIMIZER, online_anchor: float = PAPER_ANCHOR) -> pd.DataFrame:
    """Run everything on every stream; results.parquet, and the rolling-error figure of the first.
    ``k``: every adapting method's window of recent examples (None: the model's K)."""
    rows = []
    for seed, (name, table) in enumerate(streams):
        for m in methods:
            s = run_stream(table, m, prior, plain, out / "runs" / f"{name}-{m}", mixture=mixture, name=name, seed=seed,
                           k=k, max_grad_norm=max_grad_norm, online_optimizer=online_optimizer,
                           online_anchor=online_anchor)
            errs = errors_of(out, name, m)
            segs, recur = segment_rmse(errs, table.tasks)
            rows.append(dict(stream=name, seed=seed, method=m, rmse=s["rmse"], segment_rmse=segs, recurrence=recur,
                             matching_accuracy=s["matching_accuracy"] if m == "mole" else None,
                             n_components=s["n_components"],
                             examples_per_s=s["examples_per_s"]))
            log(f"{name} {m}: RMSE {s['rmse']:.3f}")
        for p in peers:
            errs, speed = run_peer(table, p, seed)
            (out / "peers").mkdir(parents=True, exist_ok=True)
            pd.DataFrame({"sq_error": errs}).to_parquet(out / "peers" / f"{name}-river-{p}.parquet")
            segs, recur = segment_rmse(errs, table.tasks)
            rows.append(dict(stream=name, seed=seed, method=f"river-{p}", rmse=float(np.sqrt(errs.mean())),
                             segment_rmse=segs, recurrence=recur, matching_accuracy=None, n_components=None,
                             examples_per_s=speed))
            log(f"{name} river-{p}: RMSE {rows[-1]['rmse']:.3f}")
    df = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    df.to_parquet(out / "results.parquet")
    plot_rolling(df, out, streams[0][1].tasks, streams[0][0])
    return df


#: Examples in the rolling window of the error figure.
ROLLING = 100


def errors_of(out: Path, stream_name: str, method: str) -> np.ndarray:
    """Squared error per example of one method's run in a compare directory."""
    import pyarrow.parquet as pq

    if method.startswith("river-"):
        return pd.read_parquet(out / "peers" / f"{stream_name}-{method}.parquet")["sq_error"].to_numpy()
    return -pq.read_table(out / "runs" / f"{stream_name}-{method}" / "steps.parquet", columns=["reward"])["reward"].to_numpy()


def plot_rolling(df: pd.DataFrame, out: Path, tasks: tuple[str, ...] | None, stream_name: str) -> Path:
    """Rolling RMSE of every method on one stream, the true regime shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    n = 0
    for m in df["method"].unique():
        e = errors_of(out, stream_name, m)
        n = len(e)
        roll = np.sqrt(pd.Series(e).rolling(ROLLING, min_periods=1).mean().to_numpy())
        ax.plot(roll, label=m, lw=1.2)
    if tasks:
        seg = segments_of(tasks, n)
        for s in range(int(seg.max()) + 1):
            rows = np.flatnonzero(seg == s)
            if tasks[rows[0]] != tasks[0]:
                ax.axvspan(rows[0], rows[-1], color="0.9", zorder=0)
            ax.text((rows[0] + rows[-1]) / 2, 1.01, tasks[rows[0]], transform=ax.get_xaxis_transform(),
                    ha="center", fontsize=8)
    ax.set_xlabel("example")
    ax.set_ylabel(f"RMSE, rolling {ROLLING}")
    ax.set_title(f"{stream_name}: prequential error", fontsize=10, pad=14)
    ax.legend(fontsize=8, ncol=4)
    fig.tight_layout()
    path = out / f"rolling-{stream_name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
        std = sub.rmse.std(ddof=1) if len(sub) > 1 else 0.0
        cells = [m, str(len(sub)), f"{sub.rmse.mean():.3f} ± {std:.3f}", f"{np.mean(rec):.3f}" if rec else "-",
                 f"{match.mean():.2f}" if len(match) else "-", f"{sub.examples_per_s.median():.0f}",
                 gap.text(3) if gap else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)

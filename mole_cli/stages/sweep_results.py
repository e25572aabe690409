"""`results.parquet` of a sweep (docs/FORMATS.md 4): one row per finished trial, read back from its
files: the summary fields, what the mixture did, whether the robot stayed upright, and the
trial's settings as columns; the sweep's arguments and versions as file metadata."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mole_cli.config import TrialConfig
from mole_cli.io.artefacts import read_summary
from mole_cli.report.analysis import task_matching
from mole_cli.runtime import atomic_write_bytes


@dataclass(frozen=True)
class Trial:
    """One run of the sweep: its resolved config and its directory."""

    config: TrialConfig
    out: Path


def _trial_row(trial: Trial) -> dict[str, Any] | None:
    summary = read_summary(trial.out)
    if summary is None:
        return None
    import tasks

    steps = pq.read_table(trial.out / "steps.parquet",
                          columns=["task", "segment", "active", "created", "obs", "x"]).to_pandas()
    upright = tasks.ENVS[summary["env"]].env_class.upright(np.stack(steps["obs"].to_numpy()))
    accuracy, _ = task_matching(steps["task"].astype(str).tolist(), steps["active"].astype(int).tolist())
    first_rows = steps.groupby("segment", sort=True)["task"].first()
    return {
        "env": summary["env"], "family": summary["family"], "schedule": summary["schedule"],
        "method": summary["method"], "seed": int(summary["seed"]), "steps": int(summary["steps"]),
        "return": float(summary["return"]),
        "segment_returns": [float(x) for x in summary["segment_returns"]],
        "segment_tasks": [str(x) for x in first_rows.reindex(range(len(summary["segment_returns"]))).fillna("")],
        "n_components": int(summary["n_components"]),
        "components_created": int(steps["created"].sum()),
        "matching_accuracy": float(accuracy),
        # A flipped robot scores little whatever the model: this says which returns mean that.
        "upright": float(upright.mean()),
        "first_flip": int(np.argmin(upright)) if not upright.all() else -1,  # first step not upright; -1: never
        "final_x": float(steps["x"].iloc[-1]),  # forward position (m) at the end, as the original code reported
        "wall_s": float(summary.get("wall_s", float("nan"))),
        "run_dir": str(trial.out.relative_to(trial.out.parent.parent)),
        **_settings_columns(trial.config),
    }


def _settings_columns(cfg: TrialConfig) -> dict[str, Any]:
    """The trial's settings as columns, so results filter and group by them (the full config too)."""
    lr = cfg.lr if isinstance(cfg.lr, (int, float)) else None  # a per-tensor step lives in `config`
    return {"preset": cfg.preset, "planner": cfg.planner, "n_candidates": cfg.n_candidates,
            "horizon": cfg.horizon, "precision": cfg.precision, "score": cfg.score, "k": cfg.k,
            "lr": None if lr is None else float(lr), "online_steps": cfg.online_steps,
            "online_optimizer": cfg.online_optimizer, "online_anchor": cfg.online_anchor,
            "max_grad_norm": cfg.max_grad_norm,
            "adapt": cfg.adapt, "gain_lr": float(cfg.gain_lr), "control_dt": cfg.control_dt, "heights": cfg.heights, "mixture": json.dumps(cfg.mixture, sort_keys=True),
            "prior": cfg.prior, "plain": cfg.plain, "config": cfg.to_json()}


_RESULTS_SCHEMA = pa.schema([
    ("env", pa.string()), ("family", pa.string()), ("schedule", pa.string()), ("method", pa.string()),
    ("seed", pa.int64()), ("steps", pa.int64()), ("return", pa.float64()),
    ("segment_returns", pa.list_(pa.float64())), ("segment_tasks", pa.list_(pa.string())),
    ("n_components", pa.int64()), ("components_created", pa.int64()), ("matching_accuracy", pa.float64()),
    ("upright", pa.float64()), ("first_flip", pa.int64()), ("final_x", pa.float64()), ("wall_s", pa.float64()),
    ("run_dir", pa.string()),
    ("preset", pa.string()), ("planner", pa.string()), ("n_candidates", pa.int64()), ("horizon", pa.int64()),
    ("precision", pa.string()), ("score", pa.string()), ("k", pa.int64()), ("lr", pa.float64()),
    ("online_steps", pa.int64()), ("online_optimizer", pa.string()), ("online_anchor", pa.float64()), ("max_grad_norm", pa.float64()), ("adapt", pa.string()), ("gain_lr", pa.float64()), ("control_dt", pa.float64()), ("heights", pa.string()), ("mixture", pa.string()),
    ("prior", pa.string()), ("plain", pa.string()), ("config", pa.string()),
])


def collect_results(trials: Sequence[Trial]) -> pd.DataFrame:
    """One row per finished trial of the sweep, in sweep order."""
    rows = [r for r in (_trial_row(t) for t in trials) if r is not None]
    df = pd.DataFrame(rows, columns=_RESULTS_SCHEMA.names)
    df["max_grad_norm"] = df["max_grad_norm"].astype(float)  # None (no clip) -> NaN: float64 as read back from Parquet
    return df


def write_results(df: pd.DataFrame, path: Path, sweep: dict[str, Any] | None = None) -> Path:
    """`results.parquet`, with file metadata: schema version, mole's version and the sweep's arguments."""
    from mole_cli import __version__
    from mole_cli.io.run_mcap import SCHEMA_VERSION

    schema = _RESULTS_SCHEMA.with_metadata({"mole.schema_version": SCHEMA_VERSION, "mole.version": __version__,
                                            "mole.compare": json.dumps(sweep or {}, sort_keys=True)})
    df = df.reindex(columns=schema.names)  # a column the rows lack is null
    table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return atomic_write_bytes(path, sink.getvalue().to_pybytes())

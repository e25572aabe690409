"""Run artefacts of one online-adaptation trial (docs/FORMATS.md, schema version 1).

The trial loop (paper Alg. 1, one iteration per control step) hands a `StepRecord` per step to a
`RunWriter` and does no I/O itself. The writer produces, in one directory:

- `run.mcap`      streamed while the trial runs, chunk-flushed every <= 100 steps (`run_mcap`);
- `steps.parquet` one row per step, written at `finish` (`run_parquet`);
- `summary.json`  written last and atomically: its presence marks the run finished.

Usage::

    with RunWriter(out_dir, meta, start_ns=0, dt=env.dt) as run:
        for record in trial:
            run.write(record)
        run.finish({"mean_pred_mse": ...})
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Mapping, Sequence

import numpy as np

from mole_cli.errors import MoleError
from mole_cli.io.run_mcap import (
    DEFAULT_FLUSH_EVERY,
    SCHEMA_VERSION,
    TOPIC_EVENT,
    TOPIC_PLAN,
    TOPIC_POSTERIOR,
    TOPIC_STATE,
    TOPIC_STEP,
    McapRunWriter,
    finite_or_none,
    float_list,
)
from mole_cli.io.run_parquet import StepTable
from mole_cli.runtime import atomic_write_bytes

MCAP_NAME = "run.mcap"
STEPS_NAME = "steps.parquet"
SUMMARY_NAME = "summary.json"
CONFIG_NAME = "config.json"  # the run's full resolved config: `mole trial --config` reruns it
# A compare sweep's folder: its results table, its arguments and one folder per trial.
RESULTS_NAME = "results.parquet"
COMPARE_CONFIG_NAME = "compare.json"  # the sweep's arguments: `mole compare --config` reruns it
TRIALS_DIR = "trials"

_PROB_TOL = 1e-5  # |sum(probs) - 1| allowed


@dataclass(frozen=True)
class StepRecord:
    """Everything one control step of a trial produces.

    Arrays may be numpy arrays or sequences of float; the writer copies them on `write`, so the
    loop may reuse its buffers. `probs` has one entry per mixture component (methods without a
    mixture pass `[1.0]`) and sums to 1.
    """

    t: int  # control step index, strictly increasing
    task: str  # true task label; the method never sees it
    segment: int  # schedule segment index, 0..n_segments-1
    obs: Sequence[float] | np.ndarray
    action: Sequence[float] | np.ndarray
    reward: float
    x: float  # forward position, metres
    probs: Sequence[float] | np.ndarray
    active: int  # component used for planning
    n_components: int
    created: bool  # a component was added at this step
    predicted_return: float  # planner's predicted return of the chosen sequence
    plan_ms: float  # planner wall time, milliseconds
    pred_mse: float  # model error on the newest window
    step_ms: float  # whole step wall time, milliseconds
    events: Sequence[str] = ()  # e.g. "rolled back non-finite update of component 2"


@dataclass(frozen=True)
class RunMeta:
    """What identifies a trial; goes into the `mole.run` metadata, the Parquet schema, the summary.

    `config` is the resolved config: a mapping, a dataclass instance, or a JSON string.
    """

    env: str
    family: str
    schedule: str
    method: str
    seed: int
    steps: int  # planned control steps
    n_segments: int  # schedule segments; summary.json has one return per segment
    config: Any = field(default_factory=dict)
    prior_digest: str = ""  # digest of the prior file used ("" for methods without one)
    obs_names: tuple[str, ...] = ()  # observation columns by name: `/mole/state` and the metadata
    action_names: tuple[str, ...] = ()

    def config_json(self) -> str:
        if isinstance(self.config, str):
            json.loads(self.config)  # must already be JSON
            return self.config
        config = self.config
        if dataclasses.is_dataclass(config) and not isinstance(config, type):
            config = dataclasses.asdict(config)
        return json.dumps(config, sort_keys=True, default=str)

    def identity(self) -> dict[str, Any]:
        """The summary/identity fields, with their JSON types."""
        return {"env": self.env, "family": self.family, "schedule": self.schedule,
                "method": self.method, "seed": int(self.seed), "steps": int(self.steps)}


def read_summary(run_dir: Path) -> dict[str, Any] | None:
    """The finished run's summary, or None if the run never finished (no `summary.json`)."""
    path = Path(run_dir) / SUMMARY_NAME
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise MoleError(f"cannot read run summary {path}: {err}") from None


def _floats(values: Sequence[float] | np.ndarray) -> list[float]:
    return np.asarray(values, dtype=np.float64).reshape(-1).tolist()


class RunWriter:
    """Writes one trial's artefacts into `out_dir` from the `StepRecord`s of the trial loop.

    Leaving the `with` block without `finish` (an exception, a Ctrl-C) closes `run.mcap` whole,
    with an `/mole/event` "aborted" message, and writes neither `steps.parquet` nor `summary.json`.
    """

    def __init__(self, out_dir: Path, meta: RunMeta | Mapping[str, Any], start_ns: int, dt: float,
                 flush_every: int = DEFAULT_FLUSH_EVERY, fsync: bool = True) -> None:
        self.out_dir = Path(out_dir)
        self.meta = meta if isinstance(meta, RunMeta) else RunMeta(**meta)
        if self.meta.n_segments < 1:
            raise ValueError(f"n_segments must be >= 1, got {self.meta.n_segments}")
        self.start_ns = int(start_ns)
        self.dt = float(dt)
        self._flush_every = flush_every
        self._fsync = fsync
        self._mcap: McapRunWriter | None = None
        self._table: StepTable | None = None
        self._finished = False
        self._last_t: int | None = None
        self._last: StepRecord | None = None
        self._cum_reward = 0.0
        self._segment_returns = [0.0] * self.meta.n_segments
        self._t0 = 0.0

    @property
    def mcap_path(self) -> Path:
        return self.out_dir / MCAP_NAME

    def _metadata(self) -> dict[str, str]:
        m = self.meta
        return {"schema_version": SCHEMA_VERSION, "env": m.env, "family": m.family,
                "schedule": m.schedule, "method": m.method, "seed": str(m.seed),
                "steps": str(m.steps), "dt": repr(self.dt), "config": m.config_json(),
                "prior_digest": m.prior_digest, "n_segments": str(m.n_segments),
                "start_ns": str(self.start_ns),
                **({"obs_names": json.dumps(list(m.obs_names)), "action_names": json.dumps(list(m.action_names))}
                   if m.obs_names else {})}

    def __enter__(self) -> "RunWriter":
        self.out_dir.mkdir(parents=True, exist_ok=True)
        # A rerun into the same directory must not look finished, or be half old, half new.
        for name in (SUMMARY_NAME, STEPS_NAME):
            (self.out_dir / name).unlink(missing_ok=True)
        metadata = self._metadata()
        named = (self.meta.obs_names, self.meta.action_names) if self.meta.obs_names else None
        self._mcap = McapRunWriter(self.mcap_path, metadata, self.start_ns, self.dt,
                                   flush_every=self._flush_every, fsync=self._fsync, state_names=named)
        run_json = json.dumps({k: v for k, v in metadata.items() if k != "config"}, sort_keys=True)
        self._table = StepTable(metadata["config"], run_json)
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._finished or self._mcap is None or self._mcap.closed:
            return
        reason = exc_type.__name__ if exc_type is not None else "closed without finish"
        t = 0 if self._last_t is None else self._last_t
        self._mcap.write_step(t, [(TOPIC_EVENT, {"t": t, "event": f"aborted: {reason}"})])
        self._mcap.close()

    def write(self, record: StepRecord) -> None:
        """Append one step to `run.mcap` and the Parquet buffer; checks the record's contract."""
        if self._mcap is None or self._table is None or self._finished:
            raise RuntimeError("RunWriter.write needs an open writer: use it as a context manager")
        self._check(record)
        obs, action, probs = _floats(record.obs), _floats(record.action), _floats(record.probs)
        reward = float(record.reward)
        self._cum_reward += reward
        self._segment_returns[record.segment] += reward
        t = int(record.t)
        messages: list[tuple[str, dict[str, Any]]] = [
            (TOPIC_STEP, {"t": t, "task": record.task, "segment": int(record.segment),
                          "obs": float_list(obs), "action": float_list(action),
                          "reward": finite_or_none(reward), "x": finite_or_none(record.x)}),
            (TOPIC_POSTERIOR, {"t": t, "probs": float_list(probs), "active": int(record.active),
                               "n_components": int(record.n_components),
                               "created": bool(record.created)}),
            (TOPIC_PLAN, {"t": t, "predicted_return": finite_or_none(record.predicted_return),
                          "plan_ms": finite_or_none(record.plan_ms)}),
        ]
        if self.meta.obs_names:
            messages.append((TOPIC_STATE, {"t": t, **dict(zip(self.meta.obs_names, float_list(obs))),
                                           **{f"act_{n}": v for n, v in zip(self.meta.action_names, float_list(action))}}))
        messages += [(TOPIC_EVENT, {"t": t, "event": str(e)}) for e in record.events]
        self._mcap.write_step(t, messages)
        self._table.append({
            "t": t, "task": record.task, "segment": int(record.segment), "obs": obs,
            "action": action, "reward": reward, "cum_reward": self._cum_reward,
            "x": float(record.x), "posterior": probs, "active": int(record.active),
            "n_components": int(record.n_components), "created": bool(record.created),
            "predicted_return": float(record.predicted_return), "plan_ms": float(record.plan_ms),
            "pred_mse": float(record.pred_mse), "step_ms": float(record.step_ms),
            "events": [str(e) for e in record.events],
        })
        self._last_t, self._last = t, record

    def _check(self, r: StepRecord) -> None:
        if self._last_t is not None and r.t <= self._last_t:
            raise ValueError(f"step t must strictly increase: {r.t} after {self._last_t}")
        if r.t < 0:
            raise ValueError(f"step t must be >= 0, got {r.t}")
        if not 0 <= r.segment < self.meta.n_segments:
            raise ValueError(f"segment {r.segment} outside 0..{self.meta.n_segments - 1}")
        probs = np.asarray(r.probs, dtype=np.float64).reshape(-1)
        if len(probs) != r.n_components or not 0 <= r.active < r.n_components:
            raise ValueError(f"step {r.t}: {len(probs)} probs, active {r.active}, "
                             f"n_components {r.n_components} disagree")
        if not abs(float(probs.sum()) - 1.0) <= _PROB_TOL:
            raise ValueError(f"step {r.t}: probs sum to {probs.sum()}, not 1")

    def finish(self, summary_fields: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Close `run.mcap`, write `steps.parquet`, then `summary.json` (last, atomically).

        `summary_fields` adds fields to the summary (it may set `wall_s`, not the contract fields).
        Returns the summary as written.
        """
        if self._mcap is None or self._table is None or self._finished:
            raise RuntimeError("RunWriter.finish needs an open, unfinished writer")
        summary: dict[str, Any] = {
            **self.meta.identity(),
            "steps": len(self._table),
            "return": self._cum_reward,
            "segment_returns": list(self._segment_returns),
            "n_components": int(self._last.n_components) if self._last is not None else 0,
            "prior_digest": self.meta.prior_digest,
            "schema_version": SCHEMA_VERSION,
        }
        extra = dict(summary_fields or {})
        clash = sorted(extra.keys() & summary.keys())
        if clash:
            raise ValueError(f"summary_fields may not override contract fields {clash}")
        summary["wall_s"] = time.perf_counter() - self._t0
        summary.update(extra)
        self._mcap.close()
        atomic_write_bytes(self.out_dir / STEPS_NAME, self._table.to_bytes())
        text = json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n"
        atomic_write_bytes(self.out_dir / SUMMARY_NAME, text.encode())
        self._finished = True
        return summary


def _json_safe(value: Any) -> Any:
    """Non-finite floats -> None (strict JSON has no NaN); numpy scalars -> Python scalars."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value

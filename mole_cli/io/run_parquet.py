"""`steps.parquet`: one row per control step of a trial, for analysis (docs/FORMATS.md 2).

Rows are buffered column-wise in memory and the file is written once, at the end of the trial, to
a temporary name and renamed into place. A Parquet file is only readable once its footer is
written, so streaming row groups would not make a killed trial's table readable; `run.mcap` is the
crash-tolerant record. A trial of 10^4 steps buffers a few MB.

Every value is a function of the step records alone (no clock is read here), so the same records
give byte-identical files.
"""

from __future__ import annotations

from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from mole_cli.io.run_mcap import SCHEMA_VERSION

CONFIG_KEY = b"mole.config"
SCHEMA_VERSION_KEY = b"mole.schema_version"
RUN_KEY = b"mole.run"

_FLOATS = pa.list_(pa.float64())

#: Column name -> Arrow type, in file order. Add columns freely; renaming one bumps the schema.
COLUMNS: dict[str, pa.DataType] = {
    "t": pa.int64(),
    "task": pa.string(),
    "segment": pa.int64(),
    "obs": _FLOATS,
    "action": _FLOATS,
    "reward": pa.float64(),
    "cum_reward": pa.float64(),
    "x": pa.float64(),  # forward position, metres
    "posterior": _FLOATS,
    "active": pa.int64(),
    "n_components": pa.int64(),
    "created": pa.bool_(),
    "predicted_return": pa.float64(),
    "plan_ms": pa.float64(),  # milliseconds
    "pred_mse": pa.float64(),  # model error on the newest window
    "step_ms": pa.float64(),  # milliseconds
    "events": pa.list_(pa.string()),
}


class StepTable:
    """Column buffers for `steps.parquet`; `append` one row per step, `to_bytes` at the end."""

    def __init__(self, config_json: str, run_json: str) -> None:
        self._columns: dict[str, list[Any]] = {name: [] for name in COLUMNS}
        self._metadata = {
            CONFIG_KEY: config_json.encode(),
            SCHEMA_VERSION_KEY: SCHEMA_VERSION.encode(),
            RUN_KEY: run_json.encode(),
        }

    def __len__(self) -> int:
        return len(self._columns["t"])

    def append(self, row: dict[str, Any]) -> None:
        """Add one row; `row` must have exactly the keys of `COLUMNS`."""
        if row.keys() != self._columns.keys():
            raise ValueError(f"row keys differ from steps.parquet columns: {sorted(row)}")
        for name, value in row.items():
            self._columns[name].append(value)

    def table(self) -> pa.Table:
        schema = pa.schema([pa.field(n, ty) for n, ty in COLUMNS.items()], metadata=self._metadata)
        return pa.table({n: pa.array(v, type=COLUMNS[n]) for n, v in self._columns.items()},
                        schema=schema)

    def to_bytes(self) -> bytes:
        sink = pa.BufferOutputStream()
        pq.write_table(self.table(), sink)
        return sink.getvalue().to_pybytes()

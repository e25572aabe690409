"""Reading a stream table (Parquet or CSV) and checking it before anything is trained or written."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mole_cli.errors import MoleError

FORMATS = (".parquet", ".csv")


@dataclass(frozen=True)
class StreamTable:
    """Examples in stream order. Shapes: x (N, D), y (N, 1); tasks (N,) or None."""

    x: np.ndarray
    y: np.ndarray
    features: tuple[str, ...]
    target: str
    tasks: tuple[str, ...] | None

    def __len__(self) -> int:
        return len(self.y)


def read_table(path: Path, target: str, features: list[str] | None = None,
               task_column: str | None = None) -> StreamTable:
    """The examples of ``path``; every problem is a one-line ``MoleError`` naming it."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise MoleError(f"stream table {path} has an unknown format; valid choices: {', '.join(FORMATS)}")
    if not path.is_file():
        raise MoleError(f"stream table {path} does not exist")
    if path.stat().st_size == 0:
        raise MoleError(f"stream table {path} is empty")
    try:
        table = pq.read_table(path) if path.suffix.lower() == ".parquet" else pcsv.read_csv(path)
    except (pa.ArrowInvalid, OSError) as err:
        raise MoleError(f"cannot read stream table {path}: {str(err).splitlines()[0]}") from None
    if table.num_rows == 0:
        raise MoleError(f"stream table {path} has no rows")
    names = table.column_names
    if target not in names:
        raise MoleError(f"stream table {path} has no target column {target!r}; columns: {', '.join(names)}")
    if task_column is not None and task_column not in names:
        raise MoleError(f"stream table {path} has no task column {task_column!r}; columns: {', '.join(names)}")
    chosen = features or [c for c in names if c not in (target, task_column)]
    missing = [c for c in chosen if c not in names]
    if missing:
        raise MoleError(f"stream table {path} has no feature column(s) {', '.join(missing)}; columns: {', '.join(names)}")
    if not chosen:
        raise MoleError(f"stream table {path} has no feature columns besides the target")
    cols = {}
    for c in [*chosen, target]:
        kind = table.schema.field(c).type
        if not (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_boolean(kind)):
            hint = (f"; if it names each example's regime, pass --task-column {c}"
                    if task_column is None and features is None and c != target else "")
            raise MoleError(f"stream table {path}: column {c!r} is {kind}, not numeric{hint}")
        values = table.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            raise MoleError(f"stream table {path}: column {c!r} has {int(bad.sum())} missing or non-finite "
                            f"value(s), the first in row {int(np.argmax(bad))}")
        cols[c] = values
    tasks = None
    if task_column is not None:
        tasks = tuple(str(v) for v in table.column(task_column).to_pylist())
    x = np.stack([cols[c] for c in chosen], axis=1).astype(np.float32)
    return StreamTable(x, cols[target][:, None].astype(np.float32), tuple(chosen), target, tasks)

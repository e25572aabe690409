"""The aggregated data set of the MBRL loop (paper Sec. 6 (5)): whole rollouts, kept across iterations.

Meta-training draws windows of K + M contiguous transitions from inside single rollouts (a task
is one rollout, docs/REFERENCE.md); the plain model trains on all transitions. Rollouts are split
into train and validation by rollout, so no validation window shares a rollout with training.

On disk: Parquet, one row per transition with columns ``rollout``, ``t``, ``iteration``,
``obs``, ``action``, ``next_obs`` (list<float32>), ``task`` (str) and any extra per-row columns
(e.g. task parameters); the schema metadata key ``mole.buffer`` holds the schema version and
dims. Pages carry CRC checksums, so a corrupted file is an error rather than silent garbage.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.learning.transitions import Transitions
from mole_cli.runtime import atomic_write_bytes

SCHEMA_VERSION = "1"
#: Where a meta-training window's K support transitions lie: just before its M query ones (the
#: paper's), or apart from them in the same rollout.
SUPPORT_PLACEMENTS = ("before", "apart")
_META_KEY = b"mole.buffer"
_RESERVED = ("rollout", "t", "iteration", "obs", "action", "next_obs", "task")


@dataclass(frozen=True)
class Rollout:
    """One rollout. Shapes: obs (T+1, S), action (T, A); ``tasks`` and each extra have T rows."""

    obs: Tensor
    action: Tensor
    tasks: tuple[str, ...]
    iteration: int = 0
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.action.shape[0])

    def transitions(self) -> Transitions:
        """Shapes: -> (T, ...)."""
        return Transitions(self.obs[:-1], self.action, self.obs[1:])


class RolloutBuffer:
    """Whole rollouts of one observation/action size, aggregated across MBRL iterations."""

    def __init__(self, obs_dim: int, action_dim: int) -> None:
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.rollouts: list[Rollout] = []
        self._flat: Transitions | None = None  # cache of all_transitions(), reset on add
        self._offsets: np.ndarray | None = None
        self._apart: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}  # (K, M) -> placements

    def __len__(self) -> int:
        """Number of transitions."""
        return sum(len(r) for r in self.rollouts)

    @property
    def n_rollouts(self) -> int:
        return len(self.rollouts)

    def add(self, obs: Tensor | np.ndarray, action: Tensor | np.ndarray, tasks: str | Sequence[str],
            iteration: int = 0, extras: dict[str, np.ndarray] | None = None) -> int:
        """Append one rollout and return its index.

        Shapes: obs (T+1, S), action (T, A); ``tasks`` one label or T labels; each extra T rows.
        """
        # Copies: the caller may reuse its arrays for the next rollout.
        obs_t = torch.as_tensor(obs, dtype=torch.float32).detach().cpu().clone()
        act_t = torch.as_tensor(action, dtype=torch.float32).detach().cpu().clone()
        n = act_t.shape[0] if act_t.dim() == 2 else -1
        if obs_t.dim() != 2 or act_t.dim() != 2 or obs_t.shape != (n + 1, self.obs_dim) \
                or act_t.shape[1] != self.action_dim or n < 1:
            raise MoleError(f"a rollout needs obs (T+1, {self.obs_dim}) and action (T, {self.action_dim}) "
                            f"with T >= 1; got {tuple(obs_t.shape)} and {tuple(act_t.shape)}")
        labels = (tasks,) * n if isinstance(tasks, str) else tuple(str(x) for x in tasks)
        if len(labels) != n:
            raise MoleError(f"a rollout of {n} steps needs {n} task labels; got {len(labels)}")
        extra = {}
        for name, values in (extras or {}).items():
            if name in _RESERVED:
                raise MoleError(f"extra column {name!r} clashes with a built-in one ({', '.join(_RESERVED)})")
            arr = np.array(values, copy=True)
            if arr.ndim not in (1, 2) or arr.shape[0] != n:
                raise MoleError(f"extra column {name!r} needs {n} rows (1-D or 2-D); got shape {arr.shape}")
            extra[name] = arr
        if self.rollouts and set(extra) != set(self.rollouts[0].extras):
            raise MoleError(f"every rollout needs the same extra columns; had "
                            f"{sorted(self.rollouts[0].extras)}, got {sorted(extra)}")
        self.rollouts.append(Rollout(obs_t, act_t, labels, int(iteration), extra))
        self._flat = self._offsets = None
        self._apart = {}
        return len(self.rollouts) - 1

    def extend(self, other: "RolloutBuffer") -> None:
        """Aggregate another buffer's rollouts (e.g. a new MBRL iteration's) into this one."""
        for r in other.rollouts:
            self.add(r.obs, r.action, r.tasks, r.iteration, r.extras)

    def all_transitions(self) -> Transitions:
        """Every transition of every rollout. Shapes: -> (N, ...)."""
        if not self.rollouts:
            raise MoleError("the rollout buffer is empty")
        if self._flat is None:
            self._flat = Transitions.cat([r.transitions() for r in self.rollouts])
            self._offsets = np.cumsum([0] + [len(r) for r in self.rollouts])
        return self._flat

    def tasks(self) -> list[str]:
        """The task label of every transition, in all_transitions() order."""
        return [label for r in self.rollouts for label in r.tasks]

    def sample_windows(self, n: int, k: int, m: int, generator: torch.Generator,
                       support: str = "before") -> Transitions:
        """``n`` windows of K support then M query transitions, each inside one rollout.

        ``support="before"`` (the paper's): K + M contiguous transitions, every valid start over
        all rollouts equally likely (with replacement), so longer rollouts give proportionally
        more windows. ``support="apart"``: the M query transitions as before, the K support ones
        contiguous from elsewhere in the same rollout, not overlapping the query (each valid
        placement equally likely); the step then sees the task, not the query's own stretch of
        trajectory. Shapes: -> (n, K + M, ...).
        """
        if support not in SUPPORT_PLACEMENTS:
            raise MoleError(f"unknown support placement {support!r}; valid choices: {', '.join(SUPPORT_PLACEMENTS)}")
        if support == "apart":
            return self._sample_apart(n, k, m, generator)
        length = k + m
        flat = self.all_transitions()
        lengths = np.array([len(r) for r in self.rollouts])
        starts_per = np.maximum(lengths - length + 1, 0)
        total = int(starts_per.sum())
        if total == 0 or n < 1:
            raise MoleError(f"no rollout holds a window of K + M = {length} transitions "
                            f"(longest: {int(lengths.max())}); collect longer rollouts or lower K/M")
        draw = torch.randint(total, (n,), generator=generator).numpy()
        cum = np.cumsum(starts_per)
        which = np.searchsorted(cum, draw, side="right")  # rollout of each draw
        start = draw - (cum[which] - starts_per[which]) + self._offsets[which]
        idx = torch.as_tensor(start[:, None] + np.arange(length)[None, :], dtype=torch.long)
        return Transitions(flat.obs[idx], flat.action[idx], flat.next_obs[idx])

    def _sample_apart(self, n: int, k: int, m: int, generator: torch.Generator) -> Transitions:
        flat = self.all_transitions()
        if (k, m) not in self._apart:
            # Every (rollout, query start) with at least one support placement, and how many it
            # has: a support block ending at or before the query, or starting at or after its end.
            offsets, queries, counts = [], [], []
            for r, ro in enumerate(self.rollouts):
                q = np.arange(max(len(ro) - m + 1, 0))
                c = np.maximum(q - k + 1, 0) + np.maximum(len(ro) - k - q - m + 1, 0)
                keep = c > 0
                offsets.append(np.full(int(keep.sum()), self._offsets[r]))
                queries.append(q[keep])
                counts.append(c[keep])
            self._apart[k, m] = tuple(np.concatenate(a) for a in (offsets, queries, counts))
        offset, query, count = self._apart[k, m]
        if len(query) == 0 or n < 1:
            raise MoleError(f"no rollout holds a query of M = {m} and a separate support of K = {k} "
                            f"transitions; collect longer rollouts or lower K/M")
        draw = torch.randint(len(query), (n,), generator=generator).numpy()
        q, c = query[draw], count[draw]
        u = (torch.rand(n, generator=generator, dtype=torch.float64).numpy() * c).astype(np.int64)
        before = np.maximum(q - k + 1, 0)  # placements ending at or before the query's start
        s = np.where(u < before, u, q + m + (u - before))
        idx = np.concatenate([s[:, None] + np.arange(k)[None, :], q[:, None] + np.arange(m)[None, :]], axis=1)
        idx = torch.as_tensor(idx + offset[draw][:, None], dtype=torch.long)
        return Transitions(flat.obs[idx], flat.action[idx], flat.next_obs[idx])

    def split(self, val_fraction: float, generator: torch.Generator) -> tuple["RolloutBuffer", "RolloutBuffer"]:
        """(train, validation) by whole rollout; validation gets round(fraction · R) rollouts,
        at least one when there are two or more rollouts and the fraction is positive."""
        if not 0.0 <= val_fraction < 1.0:
            raise MoleError(f"val_fraction must be in [0, 1); got {val_fraction}")
        r = self.n_rollouts
        n_val = min(r - 1, max(1 if val_fraction > 0 else 0, round(val_fraction * r))) if r > 1 else 0
        order = torch.randperm(r, generator=generator).tolist()
        val_ids = set(order[:n_val])
        train, val = RolloutBuffer(self.obs_dim, self.action_dim), RolloutBuffer(self.obs_dim, self.action_dim)
        for i, ro in enumerate(self.rollouts):
            (val if i in val_ids else train).rollouts.append(ro)
        return train, val

    # --- Parquet ---------------------------------------------------------------------------

    def to_table(self, settings: dict | None = None) -> pa.Table:
        """The rollouts as one Arrow table; ``settings`` (JSON values: how the data was collected)
        go into its ``mole.buffer`` metadata."""
        if not self.rollouts:
            raise MoleError("the rollout buffer is empty; nothing to save")
        flat = self.all_transitions()
        rollout_col = np.concatenate([np.full(len(r), i, np.int32) for i, r in enumerate(self.rollouts)])
        columns: dict[str, pa.Array] = {
            "rollout": pa.array(rollout_col),
            "t": pa.array(np.concatenate([np.arange(len(r), dtype=np.int32) for r in self.rollouts])),
            "iteration": pa.array(np.concatenate([np.full(len(r), r.iteration, np.int32) for r in self.rollouts])),
            "obs": _list_column(flat.obs.numpy()),
            "action": _list_column(flat.action.numpy()),
            "next_obs": _list_column(flat.next_obs.numpy()),
            "task": pa.array(self.tasks(), pa.string()),
        }
        for name in self.rollouts[0].extras:
            arr = np.concatenate([r.extras[name] for r in self.rollouts])
            columns[name] = _list_column(arr) if arr.ndim == 2 else pa.array(arr)
        meta = {"schema_version": SCHEMA_VERSION, "obs_dim": self.obs_dim, "action_dim": self.action_dim}
        if settings:
            meta["settings"] = settings
        table = pa.table(columns)
        return table.replace_schema_metadata({_META_KEY: json.dumps(meta).encode()})

    def save(self, path: str | Path, settings: dict | None = None) -> Path:
        """Write atomically (temp file in the same folder, fsync, rename); returns the path."""
        sink = pa.BufferOutputStream()
        pq.write_table(self.to_table(settings), sink, write_page_checksum=True)
        return atomic_write_bytes(Path(path), sink.getvalue().to_pybytes())

    @classmethod
    def load(cls, path: str | Path) -> "RolloutBuffer":
        """Read a file written by :meth:`save`; any problem is a one-line MoleError naming it."""
        path = Path(path)
        if not path.is_file():
            raise MoleError(f"rollout file {path} does not exist")
        try:
            table = pq.read_table(path, page_checksum_verification=True)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise MoleError(f"rollout file {path} is not a readable Parquet file "
                            f"(truncated or corrupted?): {_one_line(exc)}") from None
        try:
            return cls._from_table(table)
        except (KeyError, ValueError, TypeError, AttributeError, pa.ArrowException) as exc:
            raise MoleError(f"rollout file {path} is not a mole rollout file: {_one_line(exc)}") from None
        except MoleError as exc:
            raise MoleError(f"rollout file {path}: {exc}") from None

    @classmethod
    def _from_table(cls, table: pa.Table) -> "RolloutBuffer":
        raw = (table.schema.metadata or {}).get(_META_KEY)
        if raw is None:
            raise MoleError(f"no {_META_KEY.decode()} metadata; not written by mole")
        meta = json.loads(raw)
        if str(meta.get("schema_version")) != SCHEMA_VERSION:
            raise MoleError(f"schema version {meta.get('schema_version')!r}; this mole reads {SCHEMA_VERSION}")
        s, a = int(meta["obs_dim"]), int(meta["action_dim"])
        missing = [c for c in _RESERVED if c not in table.column_names]
        if missing:
            raise MoleError(f"missing columns {', '.join(missing)}")
        if table.num_rows == 0:
            raise MoleError("holds no transitions")
        rollout = table.column("rollout").to_numpy()
        t = table.column("t").to_numpy()
        obs = _list_values(table.column("obs"), s, "obs")
        action = _list_values(table.column("action"), a, "action")
        next_obs = _list_values(table.column("next_obs"), s, "next_obs")
        iteration = table.column("iteration").to_numpy()
        tasks = table.column("task").to_pylist()
        extra_names = [c for c in table.column_names if c not in _RESERVED]
        extras = {}
        for name in extra_names:
            col = table.column(name)
            extras[name] = (_list_values(col, None, name) if pa.types.is_list(col.type)
                            else np.asarray(col.to_numpy(zero_copy_only=False)))
        order = np.lexsort((t, rollout))
        buf = cls(s, a)
        bounds = np.flatnonzero(np.diff(rollout[order])) + 1
        for rows in np.split(order, bounds):
            if not np.array_equal(t[rows], np.arange(len(rows))):
                raise MoleError(f"rollout {int(rollout[rows[0]])} has steps that are missing or repeated")
            if not np.array_equal(next_obs[rows[:-1]], obs[rows[1:]]):
                raise MoleError(f"rollout {int(rollout[rows[0]])}: next_obs does not match the next obs")
            full_obs = np.concatenate([obs[rows], next_obs[rows[-1:]]])
            buf.add(full_obs, action[rows], [tasks[i] for i in rows], int(iteration[rows[0]]),
                    {name: v[rows] for name, v in extras.items()})
        return buf


def _list_column(values: np.ndarray) -> pa.ListArray:
    """Shapes: (N, D) -> N lists of D values."""
    n, d = values.shape
    offsets = pa.array(np.arange(0, (n + 1) * d, d, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, pa.array(np.ascontiguousarray(values).reshape(-1)))


def _list_values(column: pa.ChunkedArray, width: int | None, name: str) -> np.ndarray:
    """A list column back to a 2-D array, checking every row has the same length."""
    arr = column.combine_chunks()
    if not pa.types.is_list(arr.type) and not pa.types.is_large_list(arr.type):
        raise MoleError(f"column {name!r} is {arr.type}, not a list")
    lengths = arr.value_lengths().to_numpy(zero_copy_only=False)
    width = int(lengths[0]) if width is None and len(lengths) else width
    if len(lengths) and not (lengths == width).all():
        raise MoleError(f"column {name!r} must hold {width} values per row")
    return np.asarray(arr.flatten().to_numpy(zero_copy_only=False)).reshape(len(arr), width or 0)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__

"""`mole info FILE`: what a run or model file holds, and whether it is whole (docs/FORMATS.md).

Kinds: `.mcap` (a trial's time series), `.parquet` (steps, rollouts, results), `.safetensors`
(model weights). Reading never unpickles and never trusts a file to be whole: an MCAP is read
front to back with the non-seeking stream reader, so a file cut mid-write reports the messages in
its complete chunks and `ok = False`.
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from rich.table import Table
from rich.text import Text

from mole_cli.errors import MoleError

_VALUE_CHARS = 100  # longer values (a config JSON) are shortened for display


@dataclass
class Description:
    """What `describe` found: display lines of (key, value), and whether the file is whole."""

    path: Path
    kind: str  # "mcap" | "parquet" | "safetensors"
    ok: bool = True
    lines: list[tuple[str, str]] = field(default_factory=list)

    def add(self, key: str, value: object) -> None:
        self.lines.append((key, str(value)))

    def fail(self, problem: str) -> None:
        self.ok = False
        self.add("problem", problem)

    def to_json(self) -> dict:
        """Machine-readable form: path, kind, whole, and every line (long values shortened as in the table)."""
        return {"path": str(self.path), "kind": self.kind, "whole": self.ok,
                "fields": [{"key": k, "value": v} for k, v in self.lines]}

    def get(self, key: str) -> str | None:
        """The value of the first line named `key`, or None."""
        return next((v for k, v in self.lines if k == key), None)


def _short(value: str) -> str:
    return value if len(value) <= _VALUE_CHARS else value[: _VALUE_CHARS - 3] + "..."


def _describe_mcap(path: Path, d: Description) -> None:
    from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: Counter[int] = Counter()
    metadata: list[Metadata] = []
    first = last = None
    whole, error = False, ""
    with open(path, "rb") as fh:
        reader = StreamReader(fh, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Message):
                    counts[record.channel_id] += 1
                    first = record.log_time if first is None else min(first, record.log_time)
                    last = record.log_time if last is None else max(last, record.log_time)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Metadata):
                    metadata.append(record)
                elif isinstance(record, Header):
                    d.add("writer", record.library)
                elif isinstance(record, Footer):
                    whole = True
        # A file cut mid-record surfaces as EndOfFile, a short struct read, or a chunk that fails
        # to decompress or to match its CRC; all mean "the rest is unreadable".
        except Exception as err:  # noqa: BLE001
            error = f"{type(err).__name__}: {err}".rstrip(": ")
    total = sum(counts.values())
    if whole:
        d.add("whole", "yes (summary and footer present)")
    else:
        d.fail(f"truncated or corrupt after {total} readable messages ({error or 'no footer'})")
    d.add("messages", total)
    for cid, channel in sorted(channels.items()):
        schema = schemas.get(channel.schema_id)
        kind = f"{channel.message_encoding}, {schema.name} ({schema.encoding})" if schema else \
            channel.message_encoding
        d.add(f"topic {channel.topic}", f"{counts[cid]} messages [{kind}]")
    if first is not None and last is not None:
        d.add("time range", f"{first} .. {last} ns ({(last - first) / 1e9:.3f} s)")
    run = next((m for m in metadata if m.name == "mole.run"), None)
    d.add("schema version", run.metadata.get("schema_version", "?") if run else
          "none (no mole.run metadata)")
    for m in metadata:
        for key, value in m.metadata.items():
            d.add(f"{m.name}.{key}", _short(value))


def _describe_parquet(path: Path, d: Description) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)  # whole read: a bad data page must show here, not later
    except (pa.ArrowException, OSError) as err:
        d.fail(f"unreadable Parquet: {err}")
        return
    d.add("whole", "yes")
    d.add("rows", table.num_rows)
    for f in table.schema:
        d.add(f"column {f.name}", f.type)
    meta = table.schema.metadata or {}
    buffer = _rollout_header(meta)
    if buffer is not None:  # a rollout file: its header holds the version and how it was collected
        d.add("contents", "rollouts (mole collect or a meta-train run's data/)")
        d.add("schema version", buffer.get("schema_version", "none (not in mole.buffer)"))
        for key, value in (buffer.get("settings") or {}).items():
            d.add(f"collected {key}", _short(json.dumps(value) if not isinstance(value, str) else value))
    else:
        version = meta.get(b"mole.schema_version")
        d.add("schema version", version.decode() if version else "none (no mole.schema_version)")
    for key, value in meta.items():
        if key.startswith(b"mole.") and key != b"mole.schema_version":
            d.add(key.decode(), _short(value.decode(errors="replace")))


def _rollout_header(meta: dict) -> dict | None:
    """The ``mole.buffer`` JSON of a rollout file, or None (another Parquet, or not an object)."""
    try:
        header = json.loads(meta[b"mole.buffer"])
    except (KeyError, ValueError):
        return None
    return header if isinstance(header, dict) else None


def _describe_safetensors(path: Path, d: Description) -> None:
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="numpy") as f:
            names = sorted(f.keys())
            shapes = {n: (f.get_slice(n).get_dtype(), f.get_slice(n).get_shape()) for n in names}
            meta = f.metadata() or {}
    except (SafetensorError, OSError, ValueError) as err:
        d.fail(f"unreadable safetensors: {err}")
        return
    d.add("whole", "yes (header and data sizes agree)")
    d.add("tensors", len(names))
    for name, (dtype, shape) in shapes.items():
        d.add(f"tensor {name}", f"{dtype} {list(shape)}")
    for key in ("architecture", "env", "family"):  # the ones a user checks first
        if key in meta:
            d.add(key, _short(meta[key]))
    for key, value in sorted(meta.items()):
        if key not in ("architecture", "env", "family"):
            d.add(f"metadata {key}", _short(value))


_KINDS: dict[str, tuple[str, Callable[[Path, Description], None]]] = {
    ".mcap": ("mcap", _describe_mcap),
    ".parquet": ("parquet", _describe_parquet),
    ".safetensors": ("safetensors", _describe_safetensors),
}


def describe(path: Path | str) -> Description:
    """Describe a run or model file; `ok` is False when it is truncated or unreadable.

    Raises MoleError for a missing file or an unsupported kind.
    """
    path = Path(path)
    kinds = ", ".join(_KINDS)
    if path.suffix not in _KINDS:
        raise MoleError(f"cannot describe {path}: unknown file kind {path.suffix or '(none)'!r}; "
                        f"supported kinds: {kinds}")
    if path.is_dir():
        raise MoleError(f"cannot describe {path}: it is a directory; give one of its files "
                        f"(supported kinds: {kinds})")
    if not path.is_file():
        raise MoleError(f"cannot describe {path}: no such file (supported kinds: {kinds})")
    kind, describe_kind = _KINDS[path.suffix]
    d = Description(path=path, kind=kind)
    d.add("file", path)
    d.add("size", f"{path.stat().st_size} bytes")
    try:
        describe_kind(path, d)
    except (OSError, struct.error, json.JSONDecodeError) as err:  # a read failing outside a reader
        d.fail(f"{type(err).__name__}: {err}")
    return d


def render(d: Description) -> Table:
    """A two-column rich table of the description, titled with the file kind and its state."""
    state = Text("whole", style="green") if d.ok else Text("NOT WHOLE", style="bold red")
    table = Table(title=Text.assemble(f"{d.kind} ", state), show_header=False, box=None)
    table.add_column("key", style="bold")
    table.add_column("value", overflow="fold")
    for key, value in d.lines:
        # Text, not a str: values like "[json, ...]" must not be read as rich markup.
        table.add_row(key, Text(value, style="red" if key == "problem" else ""))
    return table

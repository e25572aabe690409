"""`run.mcap`: one trial as time series that Foxglove and the plain `mcap` reader can open.

Implements the file contract of docs/FORMATS.md 1 (schema version 1): JSON messages with a JSON
Schema per topic (each within the subset Foxglove's JSON-Schema parser accepts: one `type` string per
field), events also as `foxglove.Log` (protobuf, from `foxglove-schemas-protobuf`) so Foxglove's Log
panel lists them, the observation and action by name on `/mole/state` for plotting,
`log_time = start_ns + t * dt * 1e9`, a `mole.run` metadata record, and chunks
that are closed and flushed to disk every `flush_every` steps, so a trial killed at any moment
leaves a file whose earlier chunks are readable with `mcap.stream_reader.StreamReader`.

Field names here are a promise to other programs: renaming one is a schema version bump.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import IO, Any, Mapping, Sequence

from mcap.writer import CompressionType, Writer

SCHEMA_VERSION = "1"
METADATA_NAME = "mole.run"
TOPIC_STEP = "/mole/step"
TOPIC_POSTERIOR = "/mole/posterior"
TOPIC_PLAN = "/mole/plan"
TOPIC_EVENT = "/mole/event"
TOPIC_LOG = "/mole/log"  # the events again, as foxglove.Log
TOPIC_STATE = "/mole/state"  # observation and action by name (written when the run names them)
#: The topics every step writes one message to (the event topic only has messages when one happens).
STEP_TOPICS = (TOPIC_STEP, TOPIC_POSTERIOR, TOPIC_PLAN)
#: Keys of the `mole.run` metadata record that the contract promises.
METADATA_KEYS = (
    "schema_version", "env", "family", "schedule", "method", "seed", "steps", "dt", "config",
    "prior_digest",
)

DEFAULT_FLUSH_EVERY = 100  # steps between forced chunk boundaries (contract: at most 100)
DEFAULT_FLUSH_SECONDS = 2.0  # ...or after this much wall time, whichever comes first
_CHUNK_SIZE = 512 * 1024  # bytes; a soft cap, the step-count flush usually closes chunks first

# A non-finite value (a diverged model) is written as null, because JSON has no NaN and Foxglove
# rejects the bare token. The schema still says "number": Foxglove's parser takes one type name per
# field (a ["number", "null"] union is refused), and a null value in a message is fine.
_NUM = {"type": "number", "description": "null when not finite"}
_NUM_LIST = {"type": "array", "items": {"type": "number"}}
_T = {"type": "integer", "minimum": 0, "description": "control step index"}


def _object_schema(title: str, properties: dict[str, Any]) -> bytes:
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }
    return json.dumps(schema, sort_keys=True).encode()


#: topic -> (schema name, JSON Schema bytes)
SCHEMAS: dict[str, tuple[str, bytes]] = {
    TOPIC_STEP: ("mole.Step", _object_schema("mole.Step", {
        "t": _T,
        "task": {"type": "string", "description": "true task label (never seen by the method)"},
        "segment": {"type": "integer", "description": "schedule segment index"},
        "obs": _NUM_LIST,
        "action": _NUM_LIST,
        "reward": _NUM,
        "x": {**_NUM, "description": "forward position, metres"},
    })),
    TOPIC_POSTERIOR: ("mole.Posterior", _object_schema("mole.Posterior", {
        "t": _T,
        "probs": {**_NUM_LIST, "description": "posterior over mixture components, sums to 1"},
        "active": {"type": "integer", "description": "component used for planning"},
        "n_components": {"type": "integer"},
        "created": {"type": "boolean", "description": "a component was added at this step"},
    })),
    TOPIC_PLAN: ("mole.Plan", _object_schema("mole.Plan", {
        "t": _T,
        "predicted_return": _NUM,
        "plan_ms": {**_NUM, "description": "planner wall time, milliseconds"},
    })),
    TOPIC_EVENT: ("mole.Event", _object_schema("mole.Event", {
        "t": _T,
        "event": {"type": "string", "description": "e.g. a rolled-back non-finite update"},
    })),
}


def state_schema(obs_names: Sequence[str], action_names: Sequence[str]) -> bytes:
    """`/mole/state`: one number field per observation column and per action (`act_<name>`)."""
    fields = {"t": _T, **{n: _NUM for n in obs_names}, **{f"act_{n}": _NUM for n in action_names}}
    return _object_schema("mole.State", fields)


def _log_schema() -> tuple[bytes, type]:
    """foxglove.Log's protobuf schema (a FileDescriptorSet of its file and the files it imports)."""
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    files, seen = FileDescriptorSet(), set()

    def add(file_descriptor) -> None:
        if file_descriptor.name in seen:
            return
        seen.add(file_descriptor.name)
        for dependency in file_descriptor.dependencies:
            add(dependency)
        file_descriptor.CopyToProto(files.file.add())

    add(Log.DESCRIPTOR.file)
    return files.SerializeToString(), Log


def finite_or_none(value: float) -> float | None:
    """A float for JSON: non-finite values become None (JSON null)."""
    value = float(value)
    return value if math.isfinite(value) else None


def float_list(values: Sequence[float]) -> list[float | None]:
    return [finite_or_none(v) for v in values]


def _compression() -> CompressionType:
    try:
        import zstandard  # noqa: F401  (mcap's optional zstd codec)
    except ImportError:
        return CompressionType.NONE
    return CompressionType.ZSTD


class McapRunWriter:
    """Streams a trial into `run.mcap`; one `write_step` per control step.

    Crash safety: the mcap writer keeps the open chunk in memory. Every `flush_every` steps or
    `flush_seconds` of wall time, whichever comes first (and after the first step, so a live file
    shows something), `Writer.flush()` closes the chunk and writes it out; we then fsync. A kill
    loses only the steps since the last flush: at most 100 steps, and at most 2 s of a slow run.
    """

    def __init__(self, path: Path, metadata: Mapping[str, str], start_ns: int, dt: float,
                 flush_every: int = DEFAULT_FLUSH_EVERY, fsync: bool = True,
                 flush_seconds: float = DEFAULT_FLUSH_SECONDS,
                 state_names: tuple[Sequence[str], Sequence[str]] | None = None) -> None:
        if not 1 <= flush_every <= DEFAULT_FLUSH_EVERY:
            raise ValueError(f"flush_every must be in 1..{DEFAULT_FLUSH_EVERY}, got {flush_every}")
        if dt * 1e9 < 1.0:
            raise ValueError(f"dt must be at least 1 ns so log times strictly increase, got {dt}")
        missing = [k for k in METADATA_KEYS if k not in metadata]
        if missing:
            raise ValueError(f"mole.run metadata lacks {missing}")
        self._start_ns = int(start_ns)
        self._dt = float(dt)
        self._flush_every = flush_every
        self._flush_seconds = float(flush_seconds)
        self._fsync = fsync
        self._count = 0
        self._last_flush = time.monotonic()
        self._fh: IO[bytes] | None = open(path, "wb")
        self._writer = Writer(self._fh, chunk_size=_CHUNK_SIZE, compression=_compression())
        self._writer.start(profile="", library="mole")
        # Metadata goes straight to the data section (not into a chunk): readable even if cut.
        self._writer.add_metadata(METADATA_NAME, {k: str(v) for k, v in metadata.items()})
        self._channels: dict[str, int] = {}
        for topic, (name, schema) in SCHEMAS.items():
            schema_id = self._writer.register_schema(name=name, encoding="jsonschema", data=schema)
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id)
        if state_names is not None:
            schema_id = self._writer.register_schema(name="mole.State", encoding="jsonschema",
                                                     data=state_schema(*state_names))
            self._channels[TOPIC_STATE] = self._writer.register_channel(
                topic=TOPIC_STATE, message_encoding="json", schema_id=schema_id)
        log_schema, self._log_type = _log_schema()
        schema_id = self._writer.register_schema(name="foxglove.Log", encoding="protobuf", data=log_schema)
        self._channels[TOPIC_LOG] = self._writer.register_channel(
            topic=TOPIC_LOG, message_encoding="protobuf", schema_id=schema_id)

    @property
    def closed(self) -> bool:
        return self._fh is None

    def log_time(self, t: int) -> int:
        """Integer nanoseconds of step t on the run's clock."""
        return self._start_ns + round(t * self._dt * 1e9)

    def write_step(self, t: int, messages: Sequence[tuple[str, Mapping[str, Any]]]) -> None:
        """Write one step's (topic, JSON-able dict) messages, all at step t's log time."""
        if self._fh is None:
            raise RuntimeError("run.mcap is already closed")
        stamp = self.log_time(t)
        for topic, payload in messages:
            if topic == TOPIC_EVENT:  # and once more for Foxglove's Log panel
                log = self._log_type(message=str(payload["event"]), name="mole", level=self._log_type.WARNING)
                log.timestamp.FromNanoseconds(stamp)
                self._writer.add_message(self._channels[TOPIC_LOG], log_time=stamp, data=log.SerializeToString(),
                                         publish_time=stamp, sequence=t)
            data = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
            self._writer.add_message(self._channels[topic], log_time=stamp, data=data,
                                     publish_time=stamp, sequence=t)
        self._count += 1
        if (self._count == 1 or self._count % self._flush_every == 0
                or time.monotonic() - self._last_flush >= self._flush_seconds):
            self.flush()

    def flush(self) -> None:
        """Close the open chunk, write it out and (optionally) fsync."""
        assert self._fh is not None
        if hasattr(self._writer, "flush"):
            self._writer.flush()  # mcap >= 1.6: finalises the open chunk and flushes the stream
        else:
            # Older mcap has no public way to close a chunk; its private finaliser does the same.
            self._writer._Writer__finalize_chunk()  # type: ignore[attr-defined]
            self._fh.flush()
        if self._fsync:
            os.fsync(self._fh.fileno())
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Write the summary section and footer (the file becomes whole), fsync and close."""
        if self._fh is None:
            return
        self._writer.finish()
        self._fh.flush()
        if self._fsync:
            os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None

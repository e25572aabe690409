"""Run artefacts (docs/FORMATS.md): read back with the plain mcap, pyarrow, pandas, polars APIs."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import pytest
from foxglove_schemas_protobuf.Log_pb2 import Log
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from mole_cli.io.artefacts import RunMeta, RunWriter, StepRecord, read_summary
from mole_cli.io.inspect import describe
from mole_cli.io.run_mcap import METADATA_KEYS, STEP_TOPICS, TOPIC_EVENT, TOPIC_LOG

REPO = Path(__file__).resolve().parents[1]
N_STEPS = 250
DT = 0.05  # seconds
START_NS = 1_700_000_000_000_000_000
CONFIG = {"method": "mole", "alpha": 1.0, "beta": 0.01, "window": 16, "hidden": [500, 500, 500]}
SEGMENT_STARTS = (0, 100, 180)  # steps
TASKS = ("normal", "sign-negative", "normal")


def make_meta(steps: int = N_STEPS) -> RunMeta:
    return RunMeta(env="cheetah", family="malfunction", schedule="normal:100,sign-negative:80,normal:70",
                   method="mole", seed=7, steps=steps, n_segments=3, config=CONFIG,
                   prior_digest="sha256:0123abcd")


def make_records(n: int = N_STEPS, seed: int = 0) -> list[StepRecord]:
    """A synthetic trial: the mixture grows at t=50 and t=150; one rolled-back update at t=120."""
    rng = np.random.default_rng(seed)
    records = []
    for t in range(n):
        k = 1 + (t >= 50) + (t >= 150)
        probs = rng.dirichlet(np.ones(k))
        segment = int(np.searchsorted(SEGMENT_STARTS, t, side="right") - 1)
        records.append(StepRecord(
            t=t, task=TASKS[segment], segment=segment, obs=rng.normal(size=18),
            action=rng.uniform(-1, 1, size=6), reward=float(rng.normal()), x=0.03 * t,
            probs=probs, active=int(np.argmax(probs)), n_components=k, created=t in (50, 150),
            predicted_return=float(rng.normal(5)), plan_ms=float(rng.uniform(1, 3)),
            pred_mse=float(rng.uniform(0, 0.1)), step_ms=float(rng.uniform(3, 6)),
            events=["rolled back non-finite update of component 1"] if t == 120 else []))
    return records


def write_run(out: Path, records: list[StepRecord], **summary_fields: object) -> dict:
    with RunWriter(out, make_meta(len(records)), start_ns=START_NS, dt=DT) as run:
        for r in records:
            run.write(r)
        return run.finish(summary_fields)


@pytest.fixture(scope="module")
def records() -> list[StepRecord]:
    return make_records()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory, records: list[StepRecord]) -> Path:
    out = tmp_path_factory.mktemp("run")
    write_run(out, records, mean_pred_mse=0.05)
    return out


def test_mcap_reads_with_plain_mcap_reader(run_dir: Path, records: list[StepRecord]) -> None:
    with open(run_dir / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        by_topic: dict[str, list] = {}
        logs = []
        for schema, channel, message in reader.iter_messages():
            if channel.topic == TOPIC_LOG:
                assert (schema.name, schema.encoding, channel.message_encoding) == ("foxglove.Log", "protobuf", "protobuf")
                logs.append((message.log_time, Log.FromString(message.data)))
                continue
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            json_schema = json.loads(schema.data)
            payload = json.loads(message.data)
            assert json_schema["type"] == "object"
            assert set(payload) == set(json_schema["properties"]) == set(json_schema["required"])
            by_topic.setdefault(channel.topic, []).append((message.log_time, payload))

    run = meta["mole.run"]
    assert set(METADATA_KEYS) <= set(run) and all(isinstance(v, str) for v in run.values())
    assert (run["schema_version"], run["env"], run["seed"], run["steps"]) == ("1", "cheetah", "7", "250")
    assert float(run["dt"]) == DT and json.loads(run["config"]) == CONFIG
    assert run["prior_digest"] == "sha256:0123abcd"

    for topic in STEP_TOPICS:
        msgs = by_topic[topic]
        assert [p["t"] for _, p in msgs] == list(range(N_STEPS))
        times = [lt for lt, _ in msgs]
        assert all(b > a for a, b in zip(times, times[1:]))
        assert times == [START_NS + round(t * DT * 1e9) for t in range(N_STEPS)]
    for (_, p), r in zip(by_topic["/mole/posterior"], records):
        assert abs(sum(p["probs"]) - 1.0) < 1e-5
        assert p["probs"] == pytest.approx(list(r.probs), abs=1e-15)
        assert (p["active"], p["n_components"], p["created"]) == (r.active, r.n_components, r.created)
    for (_, p), r in zip(by_topic["/mole/step"], records):
        assert p["obs"] == list(np.asarray(r.obs)) and p["reward"] == r.reward
        assert (p["task"], p["segment"], p["x"]) == (r.task, r.segment, r.x)
    assert [p["predicted_return"] for _, p in by_topic["/mole/plan"]] == [r.predicted_return for r in records]
    assert [p for _, p in by_topic[TOPIC_EVENT]] == [
        {"t": 120, "event": "rolled back non-finite update of component 1"}]
    # the same event for Foxglove's Log panel, stamped with the step's log time
    (stamp, log), = logs
    assert stamp == by_topic[TOPIC_EVENT][0][0] == log.timestamp.ToNanoseconds()
    assert (log.message, log.name, log.level) == ("rolled back non-finite update of component 1", "mole", Log.WARNING)


def test_steps_parquet_reads_in_pyarrow_pandas_polars(run_dir: Path, records: list[StepRecord]) -> None:
    path = run_dir / "steps.parquet"
    rewards = np.array([r.reward for r in records])

    table = pq.read_table(path)
    meta = table.schema.metadata
    assert json.loads(meta[b"mole.config"]) == CONFIG and meta[b"mole.schema_version"] == b"1"
    required = {"t", "task", "segment", "reward", "cum_reward", "x", "active", "n_components",
                "posterior", "pred_mse", "step_ms", "obs", "action", "created",
                "predicted_return", "plan_ms"}
    assert required <= set(table.column_names) and table.num_rows == N_STEPS

    df = pd.read_parquet(path)
    np.testing.assert_allclose(df["cum_reward"], np.cumsum(rewards), rtol=0, atol=1e-12)
    assert [list(p) for p in df["posterior"]] == [list(r.probs) for r in records]
    assert df["task"].tolist() == [r.task for r in records]
    assert df["n_components"].tolist() == [r.n_components for r in records]
    assert df["created"].sum() == 2 and df["pred_mse"].tolist() == [r.pred_mse for r in records]

    frame = pl.read_parquet(path)
    assert frame.schema["posterior"] == pl.List(pl.Float64)
    assert frame["t"].to_list() == list(range(N_STEPS))
    assert frame["reward"].to_list() == rewards.tolist()
    assert frame["action"].to_list()[3] == list(records[3].action)
    assert frame["step_ms"].to_list() == [r.step_ms for r in records]


def test_summary_fields_and_segment_returns(run_dir: Path, records: list[StepRecord]) -> None:
    summary = json.loads((run_dir / "summary.json").read_text())
    assert read_summary(run_dir) == summary
    assert {k: summary[k] for k in ("env", "family", "method", "seed", "steps")} == {
        "env": "cheetah", "family": "malfunction", "method": "mole", "seed": 7, "steps": N_STEPS}
    assert summary["schedule"] == make_meta().schedule and summary["schema_version"] == "1"
    assert summary["n_components"] == 3 and summary["mean_pred_mse"] == 0.05
    assert summary["wall_s"] >= 0.0
    seg = summary["segment_returns"]
    expected = [sum(r.reward for r in records if r.segment == i) for i in range(3)]
    assert seg == pytest.approx(expected, abs=1e-12)
    assert math.isclose(sum(seg), summary["return"], abs_tol=1e-9)
    assert summary["return"] == pd.read_parquet(run_dir / "steps.parquet")["cum_reward"].iloc[-1]


def test_same_records_give_identical_files(tmp_path: Path, records: list[StepRecord]) -> None:
    a, b = write_run(tmp_path / "a", records), write_run(tmp_path / "b", records)
    for name in ("steps.parquet", "run.mcap"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b


def test_exception_closes_mcap_whole_and_writes_no_summary(tmp_path: Path, records: list[StepRecord]) -> None:
    (tmp_path / "summary.json").write_text("{}")  # a stale marker from an earlier run
    with pytest.raises(KeyboardInterrupt):
        with RunWriter(tmp_path, make_meta(), start_ns=0, dt=DT) as run:
            assert not (tmp_path / "summary.json").exists()
            for r in records[:30]:
                run.write(r)
            raise KeyboardInterrupt
    assert not (tmp_path / "summary.json").exists() and not (tmp_path / "steps.parquet").exists()
    assert read_summary(tmp_path) is None
    with open(tmp_path / "run.mcap", "rb") as fh:
        msgs = [(c.topic, json.loads(m.data)) for _, c, m in make_reader(fh).iter_messages() if c.topic != TOPIC_LOG]
    assert sum(topic == "/mole/step" for topic, _ in msgs) == 30
    assert msgs[-1] == ("/mole/event", {"t": 29, "event": "aborted: KeyboardInterrupt"})


def test_non_finite_floats_are_null_in_mcap_and_nan_in_parquet(tmp_path: Path, records: list[StepRecord]) -> None:
    bad = [records[0], replace(records[1], predicted_return=float("nan"))]
    with RunWriter(tmp_path, make_meta(2), start_ns=0, dt=DT) as run:
        for r in bad:
            run.write(r)
        run.finish()
    with open(tmp_path / "run.mcap", "rb") as fh:
        plans = [json.loads(m.data) for _, c, m in make_reader(fh).iter_messages(topics=["/mole/plan"])]
    assert plans[1]["predicted_return"] is None
    assert math.isnan(pq.read_table(tmp_path / "steps.parquet")["predicted_return"][1].as_py())


@pytest.mark.parametrize("change, match", [
    ({"probs": [0.5, 0.4]}, "sum to"),
    ({"t": 0}, "strictly increase"),
    ({"segment": 3}, "segment 3"),
    ({"active": 2}, "disagree"),
])
def test_write_rejects_records_that_break_the_contract(tmp_path: Path, records: list[StepRecord],
                                                        change: dict, match: str) -> None:
    second = replace(records[1], **{"probs": [0.5, 0.5], "n_components": 2, **change})
    with RunWriter(tmp_path, make_meta(), start_ns=0, dt=DT) as run:
        run.write(records[0])
        with pytest.raises(ValueError, match=match):
            run.write(second)


_CHILD = """
import sys
import time
from pathlib import Path
sys.path.insert(0, sys.argv[2])
from test_artefacts import make_meta, make_records
from mole_cli.io.artefacts import RunWriter
records = make_records(2000)
with RunWriter(Path(sys.argv[1]), make_meta(2000), start_ns=0, dt=0.05) as run:
    for r in records:
        run.write(r)
        print(r.t + 1, flush=True)
        time.sleep(0.001)  # a trial step takes time; lets the parent's kill land near its mark
    time.sleep(600)  # never finishes on its own: the parent kills it
"""


def _readable_steps(path: Path) -> list[int]:
    """t of every /mole/step message a front-to-back read gets before the file ends."""
    topics: dict[int, str] = {}
    steps: list[int] = []
    with open(path, "rb") as fh:
        try:
            for record in StreamReader(fh).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message) and topics[record.channel_id] == "/mole/step":
                    steps.append(json.loads(record.data)["t"])
        except Exception:  # noqa: BLE001 -- the cut: anything after it is unreadable
            pass
    return steps


def test_sigkilled_trial_leaves_readable_chunks(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(tmp_path), str(Path(__file__).parent)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                             cwd=REPO)
    watchdog = threading.Timer(60, child.kill)
    watchdog.start()
    line = ""
    try:
        for line in child.stdout:  # type: ignore[union-attr]
            if int(line) >= 449:  # mid-chunk, 49 steps before a flush point
                child.send_signal(signal.SIGKILL)
                break
        rest, err = child.communicate()
    finally:
        watchdog.cancel()
    assert child.returncode == -signal.SIGKILL, err
    written = int([ln for ln in (line + rest).splitlines() if ln.strip()][-1])
    assert written >= 449

    steps = _readable_steps(tmp_path / "run.mcap")
    assert steps == list(range(len(steps)))
    assert written - 100 <= len(steps) <= written + 1  # +1: killed after a flush, before its print
    d = describe(tmp_path / "run.mcap")
    assert not d.ok and d.get("topic /mole/step").startswith(f"{len(steps)} messages")
    assert not (tmp_path / "summary.json").exists() and not (tmp_path / "steps.parquet").exists()

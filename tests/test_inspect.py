"""`mole info`: describe() on whole, truncated and corrupt MCAP / Parquet / safetensors files."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mcap.writer import Writer
from rich.console import Console
from safetensors.numpy import save_file

from mole_cli.errors import MoleError
from mole_cli.io.artefacts import RunMeta, RunWriter, StepRecord
from mole_cli.io.inspect import describe, render

N_STEPS = 250


@pytest.fixture(scope="module")
def run_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    meta = RunMeta(env="point", family="goal", schedule="a:250", method="kshot", seed=1,
                   steps=N_STEPS, n_segments=1, config={"k": 16})
    rng = np.random.default_rng(0)
    with RunWriter(out, meta, start_ns=0, dt=0.02) as run:
        for t in range(N_STEPS):
            run.write(StepRecord(t=t, task="a", segment=0, obs=rng.normal(size=8),
                                 action=rng.normal(size=2), reward=1.0, x=0.0, probs=[1.0],
                                 active=0, n_components=1, created=False, predicted_return=0.0,
                                 plan_ms=1.0, pred_mse=0.0, step_ms=2.0))
        run.finish()
    return out / "run.mcap"


def _count(d, key: str) -> int:
    return int(d.get(key).split()[0])


def test_whole_mcap_reports_topics_metadata_and_ok(run_mcap: Path) -> None:
    d = describe(run_mcap)
    assert d.ok and d.kind == "mcap"
    assert d.get("messages") == str(3 * N_STEPS)
    for topic in ("/mole/step", "/mole/posterior", "/mole/plan"):
        assert _count(d, f"topic {topic}") == N_STEPS
    assert "json" in d.get("topic /mole/step") and "jsonschema" in d.get("topic /mole/step")
    assert d.get("schema version") == "1" and d.get("mole.run.env") == "point"
    assert d.get("time range") == f"0 .. {(N_STEPS - 1) * 20_000_000} ns (4.980 s)"


def test_mcap_cut_in_half_reports_readable_part_and_not_ok(run_mcap: Path, tmp_path: Path) -> None:
    data = run_mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    d = describe(cut)
    assert not d.ok and "truncated" in d.get("problem")
    steps = _count(d, "topic /mole/step")
    assert 0 < steps < N_STEPS and 0 < int(d.get("messages")) < 3 * N_STEPS
    assert d.get("schema version") == "1"  # the metadata record sits before the first chunk


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all", b"\x89MCAP0\r\n"])
def test_non_mcap_bytes_are_not_ok(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    d = describe(path)
    assert not d.ok and d.get("messages") == "0"


def test_mcap_without_mole_metadata_says_so(tmp_path: Path) -> None:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    w.finish()
    path = tmp_path / "plain.mcap"
    path.write_bytes(buf.getvalue())
    d = describe(path)
    assert d.ok and d.get("schema version").startswith("none")


def test_parquet_whole_and_corrupt(tmp_path: Path) -> None:
    table = pa.table({"t": [0, 1, 2], "posterior": [[1.0], [0.5, 0.5], [1.0]]})
    table = table.replace_schema_metadata({b"mole.schema_version": b"1", b"mole.config": b'{"a": 1}'})
    path = tmp_path / "steps.parquet"
    pq.write_table(table, path)
    d = describe(path)
    assert d.ok and d.get("rows") == "3" and d.get("column t") == "int64"
    assert d.get("column posterior") == "list<element: double>"
    assert d.get("schema version") == "1" and d.get("mole.config") == '{"a": 1}'

    data = path.read_bytes()
    for name, content in [("cut.parquet", data[: len(data) // 2]), ("junk.parquet", b"PAR1junk")]:
        (tmp_path / name).write_bytes(content)
        bad = describe(tmp_path / name)
        assert not bad.ok and "Parquet" in bad.get("problem")


def test_safetensors_whole_and_corrupt(tmp_path: Path) -> None:
    path = tmp_path / "prior.safetensors"
    tensors = {"layers.0.weight": np.zeros((500, 24), np.float32), "in_mean": np.zeros(24, np.float32)}
    save_file(tensors, str(path), metadata={"architecture": "mlp:500x3", "env": "cheetah",
                                            "family": "malfunction", "trained_steps": "36000"})
    d = describe(path)
    assert d.ok and d.get("tensors") == "2"
    assert d.get("tensor layers.0.weight") == "F32 [500, 24]"
    assert (d.get("architecture"), d.get("env"), d.get("family")) == ("mlp:500x3", "cheetah", "malfunction")
    assert d.get("metadata trained_steps") == "36000"

    data = path.read_bytes()
    for name, content in [("cut.safetensors", data[:-100]), ("junk.safetensors", b"\xff" * 64)]:
        (tmp_path / name).write_bytes(content)
        bad = describe(tmp_path / name)
        assert not bad.ok and "safetensors" in bad.get("problem")


def test_unknown_kind_and_missing_file_raise_mole_error(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hi")
    with pytest.raises(MoleError, match=r"notes\.txt.*\.mcap, \.parquet, \.safetensors"):
        describe(tmp_path / "notes.txt")
    with pytest.raises(MoleError, match=r"missing\.mcap.*no such file"):
        describe(tmp_path / "missing.mcap")


def test_render_shows_every_line_without_markup_loss(run_mcap: Path, tmp_path: Path) -> None:
    console = Console(file=io.StringIO(), width=200, record=True)
    console.print(render(describe(run_mcap)))
    text = console.export_text()
    assert "mcap whole" in text and "[json, mole.Step (jsonschema)]" in text
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(run_mcap.read_bytes()[:1000])
    console.print(render(describe(cut)))
    assert "NOT WHOLE" in console.export_text()


def test_info_command_exit_codes_whole_and_cut(run_mcap: Path, tmp_path: Path, capsys) -> None:
    from mole_cli.cli import main

    def info(path: Path) -> tuple[int, str]:
        with pytest.raises(SystemExit) as exc:
            main(["info", str(path)])
        return exc.value.code, capsys.readouterr().out

    code, out = info(run_mcap)
    assert code == 0 and f"{N_STEPS} messages" in out
    cut = tmp_path / "half.mcap"
    cut.write_bytes(run_mcap.read_bytes()[: run_mcap.stat().st_size // 2])
    code, out = info(cut)
    readable = _count(describe(cut), "topic /mole/step")
    assert code == 1 and "truncated" in out and f"{readable} messages" in out


def test_a_rollout_file_shows_its_version_and_how_it_was_collected(tmp_path: Path) -> None:
    header = {"schema_version": "1", "obs_dim": 2, "action_dim": 1,
              "settings": {"policy": "mpc", "heights": "ground", "k": 64}}
    table = pa.table({"t": [0, 1]}).replace_schema_metadata({b"mole.buffer": json.dumps(header).encode()})
    path = tmp_path / "rollouts.parquet"
    pq.write_table(table, path)
    d = describe(path)
    assert d.ok and d.get("schema version") == "1" and d.get("contents").startswith("rollouts")
    assert (d.get("collected policy"), d.get("collected heights"), d.get("collected k")) == ("mpc", "ground", "64")
    pq.write_table(table.replace_schema_metadata({b"mole.buffer": b"[1, 2]"}), path)  # not a header
    assert describe(path).get("schema version").startswith("none")

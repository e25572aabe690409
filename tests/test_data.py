"""The rollout buffer (mole_cli.io.rollouts): aggregation, windows, splits and the Parquet round trip."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from mole_cli.errors import MoleError
from mole_cli.io.rollouts import RolloutBuffer

S, A = 3, 2


def _rollout(length: int, start: float):
    """obs[t, :] = start + t (so every window's contiguity is visible); action[t] = -(start + t)."""
    t = torch.arange(length + 1, dtype=torch.float32)[:, None]
    obs = (start + t).expand(length + 1, S).clone()
    obs[:, 1] *= 10
    action = -(start + t[:-1]).expand(length, A).clone()
    return obs, action


def _buffer() -> RolloutBuffer:
    buf = RolloutBuffer(S, A)
    for i, length in enumerate([30, 5, 50]):
        obs, action = _rollout(length, start=1000.0 * i)
        tasks = [f"task{i}" if t < length // 2 else f"task{i}b" for t in range(length)]
        buf.add(obs, action, tasks, iteration=i // 2,
                extras={"param": np.full(length, 0.5 * i), "vec": np.tile([i, 2.0 * i], (length, 1))})
    return buf


def test_all_transitions_concatenates_rollouts():
    buf = _buffer()
    assert len(buf) == 85 and buf.n_rollouts == 3
    flat = buf.all_transitions()
    assert flat.obs.shape == (85, S) and flat.action.shape == (85, A)
    torch.testing.assert_close(flat.next_obs[:30], buf.rollouts[0].obs[1:])
    torch.testing.assert_close(flat.obs[30:35], buf.rollouts[1].obs[:-1])
    assert buf.tasks()[0] == "task0" and buf.tasks()[29] == "task0b" and buf.tasks()[30] == "task1"


def test_windows_are_contiguous_inside_single_rollouts():
    buf = _buffer()
    w = buf.sample_windows(200, k=6, m=4, generator=torch.Generator().manual_seed(0))
    assert w.obs.shape == (200, 10, S) and w.action.shape == (200, 10, A)
    steps = w.obs[:, :, 0]
    # consecutive obs differ by exactly one time step: no window crosses into another rollout
    assert torch.all(steps[:, 1:] - steps[:, :-1] == 1)
    torch.testing.assert_close(w.next_obs[:, :-1], w.obs[:, 1:])
    torch.testing.assert_close(w.action[:, :, 0], -w.obs[:, :, 0])
    rollout_of = (steps[:, 0] // 1000).long()
    assert not torch.any(rollout_of == 1)  # the 5-step rollout cannot hold a 10-step window
    counts = torch.bincount(rollout_of, minlength=3)
    assert counts[2] > counts[0] > 0  # windows in proportion to valid starts (41 vs 21)


def test_windows_same_seed_same_windows_and_too_long_is_an_error():
    buf = _buffer()
    a = buf.sample_windows(8, 4, 4, torch.Generator().manual_seed(3))
    b = buf.sample_windows(8, 4, 4, torch.Generator().manual_seed(3))
    assert torch.equal(a.obs, b.obs)
    with pytest.raises(MoleError, match="K \\+ M = 60"):
        buf.sample_windows(1, 30, 30, torch.Generator())


def test_apart_support_lies_in_the_query_rollout_and_never_overlaps_it():
    buf = _buffer()
    k, m = 6, 4
    w = buf.sample_windows(400, k, m, torch.Generator().manual_seed(0), support="apart")
    assert w.obs.shape == (400, k + m, S)
    steps = w.obs[:, :, 0]
    support, query = steps[:, :k], steps[:, k:]
    # each block is contiguous, both lie in the same rollout, and they never share a transition
    assert torch.all(support[:, 1:] - support[:, :-1] == 1) and torch.all(query[:, 1:] - query[:, :-1] == 1)
    assert torch.equal(support[:, 0] // 1000, query[:, 0] // 1000)
    assert torch.all((support[:, -1] < query[:, 0]) | (support[:, 0] > query[:, -1]))
    assert torch.any(support[:, 0] > query[:, -1]) and torch.any(support[:, -1] < query[:, 0])
    torch.testing.assert_close(w.action[:, :, 0], -w.obs[:, :, 0])
    # the 5-step rollout cannot hold K + M; the 30-step one has query starts with no placement
    assert not torch.any(query[:, 0] // 1000 == 1)
    again = buf.sample_windows(400, k, m, torch.Generator().manual_seed(0), support="apart")
    assert torch.equal(w.obs, again.obs)
    with pytest.raises(MoleError, match="valid choices: before, apart"):
        buf.sample_windows(1, k, m, torch.Generator(), support="near")
    with pytest.raises(MoleError, match="separate support"):
        buf.sample_windows(1, 30, 30, torch.Generator(), support="apart")


def test_add_validates_shapes_labels_and_extras():
    buf = RolloutBuffer(S, A)
    obs, action = _rollout(10, 0.0)
    with pytest.raises(MoleError):
        buf.add(obs[:-1], action, "x")  # needs T+1 observations
    with pytest.raises(MoleError):
        buf.add(obs, action, ["a"] * 9)
    with pytest.raises(MoleError):
        buf.add(obs, action, "x", extras={"task": np.zeros(10)})
    buf.add(obs, action, "x", extras={"p": np.zeros(10)})
    with pytest.raises(MoleError):
        buf.add(obs, action, "x")  # extras must be the same for every rollout


def test_add_copies_the_callers_arrays():
    buf = RolloutBuffer(S, A)
    obs, action = _rollout(6, 0.0)
    arr = obs.numpy()
    buf.add(arr, action, "x")
    arr[:] = -1.0  # a collector reusing its buffer for the next rollout
    assert float(buf.rollouts[0].obs[0, 0]) == 0.0


def test_split_is_by_whole_rollout_and_seeded():
    buf = RolloutBuffer(S, A)
    for i in range(10):
        buf.add(*_rollout(8, 1000.0 * i), f"t{i}")
    train, val = buf.split(0.2, torch.Generator().manual_seed(0))
    assert train.n_rollouts == 8 and val.n_rollouts == 2
    ids = lambda b: {r.tasks[0] for r in b.rollouts}  # noqa: E731
    assert ids(train).isdisjoint(ids(val)) and len(ids(train) | ids(val)) == 10
    _, val2 = buf.split(0.2, torch.Generator().manual_seed(0))
    assert ids(val2) == ids(val)
    single = RolloutBuffer(S, A)
    single.add(*_rollout(8, 0.0), "only")
    assert single.split(0.5, torch.Generator())[1].n_rollouts == 0


def test_extend_aggregates_iterations():
    a, b = _buffer(), _buffer()
    a.extend(b)
    assert a.n_rollouts == 6 and len(a) == 170
    assert len(a.all_transitions()) == 170


def test_parquet_round_trip_with_extras(tmp_path):
    buf = _buffer()
    path = buf.save(tmp_path / "sub" / "rollouts.parquet")
    table = pq.read_table(path)
    assert table.num_rows == 85
    for col in ("rollout", "t", "obs", "action", "next_obs", "task", "param", "vec", "iteration"):
        assert col in table.column_names
    row = table.slice(31, 1).to_pylist()[0]
    assert row["rollout"] == 1 and row["t"] == 1 and row["task"] == "task1"
    assert row["obs"] == pytest.approx([1001.0, 10010.0, 1001.0])
    loaded = RolloutBuffer.load(path)
    assert loaded.n_rollouts == 3 and (loaded.obs_dim, loaded.action_dim) == (S, A)
    for r0, r1 in zip(buf.rollouts, loaded.rollouts):
        assert torch.equal(r0.obs, r1.obs) and torch.equal(r0.action, r1.action)
        assert r0.tasks == r1.tasks and r0.iteration == r1.iteration
        np.testing.assert_array_equal(r0.extras["param"], r1.extras["param"])
        np.testing.assert_array_equal(r0.extras["vec"], r1.extras["vec"])
    assert not list(tmp_path.glob("sub/.*tmp"))  # no temp file left behind


def test_load_missing_truncated_corrupted_and_foreign_files_name_the_file(tmp_path):
    path = _buffer().save(tmp_path / "r.parquet")
    data = path.read_bytes()
    cases = {
        "missing.parquet": None,
        "empty.parquet": b"",
        "truncated.parquet": data[: len(data) // 2],
        "garbage.parquet": b"not a parquet file at all" * 10,
    }
    # flip bytes in the middle of the column data (pages carry checksums)
    corrupt = bytearray(data)
    for i in range(len(data) // 3, len(data) // 3 + 64):
        corrupt[i] ^= 0xFF
    cases["corrupt.parquet"] = bytes(corrupt)
    for name, content in cases.items():
        p = tmp_path / name
        if content is not None:
            p.write_bytes(content)
        with pytest.raises(MoleError) as err:
            RolloutBuffer.load(p)
        assert name in str(err.value) and "\n" not in str(err.value)
    # a valid parquet file that mole did not write
    import pyarrow as pa
    pq.write_table(pa.table({"x": [1, 2, 3]}), tmp_path / "foreign.parquet")
    with pytest.raises(MoleError, match="foreign.parquet"):
        RolloutBuffer.load(tmp_path / "foreign.parquet")

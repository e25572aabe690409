"""Built-in benchmark streams, generated here (no download).

``friedman``: Friedman #1, y = 10 sin(π x_a x_b) + 20 (x_c − 0.5)² + 10 x_d + 5 x_e + N(0, 1) over
ten uniform features, where a regime is which five features play the roles a..e. A stream with
*global recurring abrupt* drift switches the roles at its drift points and returns to earlier ones
(the drift river's ``FriedmanDrift(drift_type="gra")`` describes); the meta-training table draws
its regimes at random from every role assignment, with other seeds and drift positions.
``point``: the analytic point task as a regression: y = s + g · a, the gain g switching sign.
"""

from __future__ import annotations

import numpy as np

from mole_cli.errors import MoleError

N_FEATURES = 10
#: The test streams' two regimes: the classic roles, and the roles moved to other features.
FRIEDMAN_REGIMES = {"A": (0, 1, 2, 3, 4), "B": (3, 5, 1, 0, 2)}
KINDS = ("friedman", "point")


def friedman_y(x: np.ndarray, roles: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    a, b, c, d, e = (x[:, r] for r in roles)
    return (10 * np.sin(np.pi * a * b) + 20 * (c - 0.5) ** 2 + 10 * d + 5 * e + rng.normal(0, 1, len(x)))


DRIFTS = ("abrupt", "gradual")


def stream(kind: str, n: int, seed: int, switches: list[int] | None = None, drift: str = "abrupt",
           width: int = 100) -> dict[str, np.ndarray]:
    """A test stream of ``n`` examples whose regime alternates A, B, A, ... at ``switches``
    (default: every n/4). ``gradual``: around each switch, over ``width`` examples, each example
    comes from the new regime with a probability rising linearly from 0 to 1 (river's
    "global and slow gradual" drift). Columns: x0..x{D-1}, y, regime (the one that generated it)."""
    if kind not in KINDS:
        raise MoleError(f"unknown stream kind {kind!r}; valid choices: {', '.join(KINDS)}")
    if drift not in DRIFTS:
        raise MoleError(f"unknown drift {drift!r}; valid choices: {', '.join(DRIFTS)}")
    if n < 1:
        raise MoleError(f"a stream needs at least 1 example, got {n}")
    switches = sorted(switches if switches is not None else [n // 4, n // 2, 3 * n // 4])
    rng = np.random.default_rng(seed)
    regime = np.zeros(n, dtype=int)
    for s in switches:
        regime[s:] = 1 - regime[s:]
    if drift == "gradual":
        abrupt, t = regime.copy(), np.arange(n)
        for s in switches:
            window = (t >= s - width // 2) & (t < s + width // 2)
            p_new = (t[window] - (s - width // 2) + 0.5) / width
            take = rng.uniform(size=int(window.sum())) < p_new
            regime[window] = np.where(take, abrupt[min(s, n - 1)], abrupt[max(s - 1, 0)])
    names = np.array(["A", "B"])[regime]
    regimes = [FRIEDMAN_REGIMES["A"], FRIEDMAN_REGIMES["B"]] if kind == "friedman" else [(1.0,), (-1.0,)]
    return _examples(kind, names, regimes, regime, rng)


def meta_train_table(kind: str, n_tasks: int, per_task: int, seed: int) -> dict[str, np.ndarray]:
    """Meta-training examples: ``n_tasks`` segments of ``per_task`` examples, each a regime drawn
    at random from the family (Friedman: any assignment of five of the ten features to the roles;
    point: any gain in [-1.5, 1.5])."""
    rng = np.random.default_rng(seed)
    if kind == "friedman":
        roles = [tuple(int(i) for i in rng.permutation(N_FEATURES)[:5]) for _ in range(n_tasks)]
    elif kind == "point":
        roles = [(float(rng.uniform(-1.5, 1.5)),) for _ in range(n_tasks)]
    else:
        raise MoleError(f"unknown stream kind {kind!r}; valid choices: {', '.join(KINDS)}")
    idx = np.repeat(np.arange(n_tasks), per_task)
    names = np.array([f"task{i}" for i in idx])
    return _examples(kind, names, roles, idx, rng)


def _examples(kind: str, names: np.ndarray, regimes: list, index: np.ndarray,
              rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = len(index)
    if kind == "friedman":
        x = rng.uniform(0, 1, size=(n, N_FEATURES))
        y = np.empty(n)
        for i, roles in enumerate(regimes):
            rows = index == i
            y[rows] = friedman_y(x[rows], roles, rng)
    else:
        x = rng.normal(0, 1, size=(n, 2))
        gains = np.array([r[0] for r in regimes], dtype=float)
        y = x[:, 0] + gains[index] * x[:, 1] + rng.normal(0, 0.05, n)
    out = {f"x{j}": x[:, j].astype(np.float32) for j in range(x.shape[1])}
    out["y"] = y.astype(np.float32)
    out["regime"] = names
    return out


def write_table(columns: dict[str, np.ndarray], path) -> None:
    """Parquet or CSV by the file name."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    table = pa.table({k: pa.array(v.tolist() if v.dtype.kind == "U" else v) for k, v in columns.items()})
    if str(path).endswith(".csv"):
        pcsv.write_csv(table, path)
    else:
        pq.write_table(table, path)

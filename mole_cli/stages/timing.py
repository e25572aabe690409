"""Timing helpers for benchmarks: medians over repeats after warm-up, interleaved when rows are
compared, and the FLOP count of an MLP forward pass."""

from __future__ import annotations

import time
from typing import Any, Callable


def time_calls(fn: Callable[[], Any], repeats: int, warmup: int = 3) -> list[float]:
    """Wall time of each of ``repeats`` calls after ``warmup`` untimed ones, in ms."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def time_interleaved(fns: list[Callable[[], Any]], repeats: int, warmup: int = 3) -> list[list[float]]:
    """``time_calls`` for several functions, one call of each in turn, so that a slow spell of a
    shared machine hits every row of a comparison alike and their ratio stays meaningful."""
    for _ in range(warmup):
        for fn in fns:
            fn()
    out: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, times in zip(fns, out):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
    return out


def time_interleaved_groups(calls: list[Callable[[], Any]], slow: list[bool], repeats: int, slow_repeats: int) -> list[list[float]]:
    """``time_interleaved`` over ``calls``, the ``slow`` ones in a group of their own with
    ``slow_repeats`` calls each; times come back in the calls' order."""
    if not any(slow) or slow_repeats >= repeats:
        return time_interleaved(calls, repeats)
    fast_t = iter(time_interleaved([c for c, x in zip(calls, slow) if not x], repeats))
    slow_t = iter(time_interleaved([c for c, x in zip(calls, slow) if x], slow_repeats))
    return [next(slow_t) if x else next(fast_t) for x in slow]


def mlp_flop(n_rows: int, sizes: list[int]) -> float:
    """FLOP of one forward pass of an MLP with layer widths ``sizes`` over ``n_rows`` inputs."""
    return float(sum(2 * n_rows * a * b for a, b in zip(sizes[:-1], sizes[1:])))

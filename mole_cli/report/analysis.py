"""What the mixture discovered, read back from a trial's per-step table.

Matching accuracy: how often the planning component matches the true task under the best
one-to-one mapping from tasks to components (the paper's Fig. 8 reading, made a number).
"""

from __future__ import annotations

import itertools
import statistics
from collections import Counter
from typing import Sequence


def task_matching(tasks: Sequence[str], active: Sequence[int]) -> tuple[float, dict[str, int]]:
    """Best one-to-one task -> component mapping and the share of steps it explains.

    Exhaustive over assignments (tasks and components are few in a trial); tasks left without a
    component count as mismatches.
    """
    if len(tasks) != len(active):
        raise ValueError("tasks and active must have one entry per step")
    if not tasks:
        return float("nan"), {}
    pairs = Counter(zip(tasks, active))
    names = sorted(set(tasks))
    comps = sorted(set(active))
    best, best_map = -1, {}
    k = min(len(names), len(comps))
    for chosen in itertools.permutations(comps, k):
        for task_subset in itertools.combinations(names, k):
            score = sum(pairs[(t, c)] for t, c in zip(task_subset, chosen))
            if score > best:
                best, best_map = score, dict(zip(task_subset, chosen))
    return best / len(tasks), best_map


def segment_components(segments: Sequence[int], active: Sequence[int]) -> dict[int, int]:
    """The most used planning component in each schedule segment."""
    out: dict[int, Counter] = {}
    for s, a in zip(segments, active):
        out.setdefault(int(s), Counter())[int(a)] += 1
    return {s: c.most_common(1)[0][0] for s, c in sorted(out.items())}


def task_switches(tasks: Sequence[str]) -> list[tuple[int, str]]:
    """The steps where the true task changes, with the task it changes to."""
    return [(t, tasks[t]) for t in range(1, len(tasks)) if tasks[t] != tasks[t - 1]]


def detected_switches(active: Sequence[int]) -> list[tuple[int, int, bool]]:
    """The steps where the planning component changes: (step, component, whether the component
    plans for the first time there, i.e. a new task rather than a recalled one)."""
    seen = {int(active[0])} if len(active) else set()
    out = []
    for t in range(1, len(active)):
        a = int(active[t])
        if a != int(active[t - 1]):
            out.append((t, a, a not in seen))
            seen.add(a)
    return out


#: A first flip this many control steps or fewer after a switch counts as "at the switch".
FLIP_AFTER_SWITCH = 100


def flips_after_switches(first_flips: Sequence[int], starts: Sequence[int],
                         tasks: Sequence[str]) -> dict:
    """Where trials' first flips fall in a time schedule (segment ``i`` starts at control step
    ``starts[i]`` with task ``tasks[i]``): how many flipped, how many in each task's segments, how
    many within ``FLIP_AFTER_SWITCH`` steps after a switch, and the median steps since it.
    A first flip < 0 means the trial never flipped."""
    flips = [int(f) for f in first_flips if f >= 0]
    seg = [max(i for i, s in enumerate(starts) if s <= f) for f in flips]
    since = [f - starts[i] for f, i in zip(flips, seg) if i > 0]
    return {
        "trials": len(first_flips),
        "flipped": len(flips),
        "by_task": dict(Counter(tasks[i] for i in seg)),
        "after_switch": sum(1 for d in since if d <= FLIP_AFTER_SWITCH),
        "median_since": float(statistics.median(since)) if since else float("nan"),
    }

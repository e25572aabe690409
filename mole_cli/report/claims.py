"""The paper's claims, each judged by the rule written beside it, from `mole compare` results.

A comparison is "yes" only when the 95% bootstrap interval of its difference (paired over seeds,
``report.intervals``) excludes the opposite; the interval is printed beside it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd

from mole_cli.report.intervals import Interval, difference
from mole_cli.report.tables import after_first_switch

FAMILIES = ("cheetah-slopes", "cheetah-malfunction", "crawler-cripple")
SCHEDULES = {
    "cheetah-slopes": ("basin", "hill", "steep", "landscape"),
    "cheetah-malfunction": ("sign-negative", "alternate500", "alternate100"),
    "crawler-cripple": ("crippled", "alternate500", "walk-turn-cripple"),
}
METHODS = ("mole", "kshot", "continued", "mbrl", "mbrl-online")
META = ("mole", "kshot", "continued")
PLAIN = ("mbrl", "mbrl-online")

Claim = tuple[str, str, str]  # (claim, verdict, numbers)


def runs(df: pd.DataFrame, schedule: str, method: str) -> pd.DataFrame:
    return df[(df["schedule"] == schedule) & (df["method"] == method)]


def mean_return(df: pd.DataFrame, schedule: str, method: str) -> float:
    return float(runs(df, schedule, method)["return"].mean())


def std_return(df: pd.DataFrame, schedule: str, method: str) -> float:
    r = runs(df, schedule, method)["return"]
    return float(r.std(ddof=1)) if len(r) > 1 else 0.0


def segment_means(df: pd.DataFrame, schedule: str, method: str, task: str) -> list[float]:
    """Mean return (over seeds) of each segment of ``task``, in schedule order."""
    rows = runs(df, schedule, method)
    if rows.empty:
        return []
    tasks = list(rows["segment_tasks"].iloc[0])
    idx = [i for i, t in enumerate(tasks) if t == task]
    return [float(np.mean([r[i] for r in rows["segment_returns"] if len(r) > i])) for i in idx]


def per_seed(df: pd.DataFrame, schedule: str, method: str) -> dict[int, float]:
    """seed -> return of ``method`` on ``schedule``."""
    rows = runs(df, schedule, method)
    return {int(s): float(r) for s, r in zip(rows["seed"], rows["return"])}


def segment_per_seed(df: pd.DataFrame, schedule: str, method: str, task: str, which: int) -> dict[int, float]:
    """seed -> return of the ``which``-th segment of ``task`` (negative counts from the end)."""
    out = {}
    for seed, tasks, rets in zip(*(runs(df, schedule, method)[c] for c in ("seed", "segment_tasks", "segment_returns"))):
        idx = [i for i, t in enumerate(tasks) if t == task]
        if idx and -len(idx) <= which < len(idx) and idx[which] < len(rets):
            out[int(seed)] = float(rets[idx[which]])
    return out


def gap(df: pd.DataFrame, schedule: str, a: str, b: str) -> Interval:
    """Return of ``a`` minus return of ``b`` on ``schedule``, with its interval."""
    return difference(per_seed(df, schedule, a), per_seed(df, schedule, b))


def horizons(df: pd.DataFrame, schedule: str | None = None) -> set[int]:
    """The planning horizons ``df``'s trials ran at (of one schedule when given); {} for files
    older than the column."""
    rows = df if schedule is None else df[df["schedule"] == schedule]
    return {int(h) for h in rows["horizon"].dropna()} if "horizon" in rows else set()


def horizon_text(hs: set[int]) -> str:
    """Horizons as text: 5, or 5/10 for trials that planned over more than one."""
    return "/".join(map(str, sorted(hs)))


def heights_of(df: pd.DataFrame, schedule: str | None = None) -> set[str]:
    """The height references ``df``'s trials observed with (of one schedule when given); files
    older than the column observed world heights."""
    rows = df if schedule is None else df[df["schedule"] == schedule]
    if "heights" not in rows:
        return {"world"} if len(rows) else set()
    return set(rows["heights"].fillna("world"))


def setting_mismatch(a: pd.DataFrame, b: pd.DataFrame, schedule: str) -> str:
    """Empty when two sets of trials of ``schedule`` planned over the same horizon (or either does
    not record it) and observed heights the same way, else what differs ("planned at horizon X
    against Y", "observed heights from the ground against the world"): either changes every
    return, so such trials are not a paired comparison of anything else."""
    ha, hb = horizons(a, schedule), horizons(b, schedule)
    if ha and hb and ha != hb:
        return f"planned at horizon {horizon_text(ha)} against {horizon_text(hb)}"
    za, zb = heights_of(a, schedule), heights_of(b, schedule)
    if za and zb and za != zb:
        return f"observed heights from the {'/'.join(sorted(za))} against the {'/'.join(sorted(zb))}"
    return ""


def fmt(x: float) -> str:
    return "nan" if not np.isfinite(x) else f"{x:.0f}"


def paired_cells(base: pd.DataFrame, other: pd.DataFrame, schedule: str, method: str) -> str:
    """Table cells for one method under two settings: each one's return mean ± std (upright share
    in brackets), then other − base paired over seeds with its interval."""
    def cell(df: pd.DataFrame) -> str:
        return (f"{fmt(mean_return(df, schedule, method))} ± {fmt(std_return(df, schedule, method))} "
                f"({runs(df, schedule, method)['upright'].mean():.2f})")
    g = difference(per_seed(other, schedule, method), per_seed(base, schedule, method))
    return f"{cell(base)} | {cell(other)} | {g.text()}"


def paired_rows(base: pd.DataFrame, other: pd.DataFrame, schedules: Iterable[str] | None = None,
                methods=METHODS) -> list[str]:
    """Markdown rows ``| schedule | method | base | other | other − base |`` for each of
    ``schedules`` (default: every schedule of ``other``, in its order) and every method both ran:
    one method under two settings."""
    return [f"| {schedule} | {m} | {paired_cells(base, other, schedule, m)} |"
            for schedule in (dict.fromkeys(other["schedule"]) if schedules is None else schedules)
            for m in methods if not runs(other, schedule, m).empty and not runs(base, schedule, m).empty]


def verdict(ok: bool) -> str:
    return "yes" if ok else "**no**"


def returns_line(df: pd.DataFrame, schedule: str, methods=METHODS) -> str:
    return ", ".join(f"{m} {fmt(mean_return(df, schedule, m))} ± {fmt(std_return(df, schedule, m))}"
                     for m in methods if not runs(df, schedule, m).empty)


def _mole_first(per: dict[str, dict[int, float]]) -> tuple[bool, str]:
    """Is MOLe above every other method (each paired difference's interval above zero)? ``per``:
    method -> seed -> value, MOLe's included; returns the verdict and the differences' text."""
    gaps = {m: difference(per.get("mole", {}), v) for m, v in per.items() if m != "mole"}
    ok = bool(gaps) and all(g.excludes_zero_above() for g in gaps.values())
    return ok, "; ".join(f"MOLe − {m} = {g.text()}" for m, g in gaps.items())


def best_claim(df: pd.DataFrame, schedule: str, label: str) -> Claim:
    """MOLe's return above every other method's, each difference's interval above zero."""
    ok, parts = _mole_first({m: per_seed(df, schedule, m) for m in METHODS if not runs(df, schedule, m).empty})
    return (f"{label}: MOLe best (rule: MOLe − each other method > 0, 95% interval)", verdict(ok),
            returns_line(df, schedule) + "; " + parts)


def best_after_switch_claim(df: pd.DataFrame, schedule: str, label: str) -> Claim:
    """MOLe above every other method on the return after the first switch."""
    per = {m: {int(s): after_first_switch(r) for s, r in zip(rows["seed"], rows["segment_returns"])}
           for m in METHODS if not (rows := runs(df, schedule, m)).empty}
    ok, parts = _mole_first(per)
    means = ", ".join(f"{m} {fmt(float(np.mean(list(v.values()))))}" for m, v in per.items())
    return (f"{label}: MOLe best after the first switch (rule: on the return from segment 1 on, MOLe − each "
            f"other method > 0, 95% interval)", verdict(ok), means + "; " + parts)


def has(df: pd.DataFrame | None, *schedules: str) -> bool:
    return df is not None and set(schedules) <= set(df["schedule"])


def terrain_claims(df: pd.DataFrame | None) -> list[Claim]:
    if df is None:
        return [("Terrain claims", "not run", "")]
    out, parts_poor, parts_similar, comps_all = [], [], [], []
    poor = similar = True
    for s in [s for s in SCHEDULES["cheetah-slopes"] if has(df, s)]:
        meta = {m: mean_return(df, s, m) for m in META}
        plain = {m: mean_return(df, s, m) for m in PLAIN}
        worst, best = min(meta, key=meta.get), max(plain, key=plain.get)
        g = gap(df, s, worst, best)
        poor &= g.excludes_zero_above()
        spread = max(meta.values()) - min(meta.values())
        scale = max(std_return(df, s, m) for m in META)
        similar &= spread <= max(scale, 0.1 * max(abs(v) for v in meta.values()))
        parts_poor.append(f"{s}: meta {'/'.join(fmt(v) for v in meta.values())}, "
                          f"plain {'/'.join(fmt(v) for v in plain.values())}, {worst} − {best} = {g.text()}")
        parts_similar.append(f"{s}: spread {fmt(spread)} vs largest std {fmt(scale)}")
        comps_all.extend(runs(df, s, "mole")["n_components"].tolist())
    out.append(("Terrain: mbrl and mbrl-online below every meta-learned method (rule: worst meta − best plain "
                "> 0, 95% interval, every schedule)", verdict(poor), "; ".join(parts_poor)))
    out.append(("Terrain: the three meta-learned methods perform similarly (rule: spread of their means ≤ the "
                "largest std or 10%)", verdict(similar), "; ".join(parts_similar)))
    comps = np.array(comps_all)
    out.append(("Terrain: MOLe keeps (mostly) one component (rule: median final count 1)",
                verdict(len(comps) > 0 and np.median(comps) <= 1),
                f"final components over all terrain trials: {', '.join(str(int(c)) for c in comps)}"))
    return out


def recall_claim(df: pd.DataFrame, schedule: str, label: str) -> Claim:
    """Posterior recognises each switch and recalls the earlier task: one component per task."""
    rows = runs(df, schedule, "mole")
    n_tasks = len({t for t in rows["segment_tasks"].iloc[0] if t})
    acc = float(rows["matching_accuracy"].mean())
    comps = rows["n_components"].to_numpy()
    ok = acc >= 0.9 and comps.max() <= n_tasks
    return (f"{label}: MOLe's posterior recognises each switch and recalls the earlier task (rule: matching "
            f"accuracy ≥ 0.9 with at most one component per task)", verdict(ok),
            f"matching accuracy {acc:.2f}; final components {', '.join(str(int(c)) for c in comps)} for {n_tasks} "
            f"tasks; components created {rows['components_created'].mean():.1f} per trial")


def malfunction_claims(df: pd.DataFrame | None, label: str = "Malfunction") -> list[Claim]:
    """The motor-malfunction claims; ``label`` starts each claim's text (the gains section's rows
    name their setting there)."""
    if df is None:
        return [(f"{label} claims", "not run", "")]
    if has(df, "sign-negative") and not runs(df, "sign-negative", "continued").empty:
        means = {m: mean_return(df, "sign-negative", m) for m in METHODS if not runs(df, "sign-negative", m).empty}
        rank = 1 + sum(v > means["continued"] for v in means.values())  # ties share a rank
        out = [(f"{label}, sign-negative: continued does well (rule: continued ranks first or second)",
                verdict(rank <= 2), returns_line(df, "sign-negative") + f"; continued ranks {rank} of {len(means)}")]
    else:
        out = [(f"{label}, sign-negative", "not run", "")]
    for s in ("alternate500", "alternate100"):
        if not has(df, s):
            out.append((f"{label}, {s}", "not run", ""))
            continue
        normal = segment_means(df, s, "continued", "normal")
        # mbrl never updates its model: whatever its normal segments lose is not forgetting.
        control = segment_means(df, s, "mbrl", "normal")
        drift = difference(segment_per_seed(df, s, "continued", "normal", -1),
                           segment_per_seed(df, s, "continued", "normal", 0))
        out.append((f"{label}, {s}: continued deteriorates over the trial (rule: its last normal segment "
                    f"− its first < 0, 95% interval)", verdict(len(normal) > 1 and drift.excludes_zero_below()),
                    f"continued normal segments {', '.join(fmt(v) for v in normal)}, last − first = "
                    f"{drift.text()}"
                    + (f"; mbrl (no online updates, so no forgetting) {', '.join(fmt(v) for v in control)}"
                       if control else "")))
        if runs(df, s, "mole").empty or runs(df, s, "kshot").empty:
            out.append((f"{label}, {s}: kshot insufficient", "not run", ""))
        else:
            g = gap(df, s, "mole", "kshot")
            out.append((f"{label}, {s}: kshot insufficient (rule: MOLe − kshot > 0, 95% interval)",
                        verdict(g.excludes_zero_above()),
                        returns_line(df, s, ("mole", "kshot")) + f"; MOLe − kshot = {g.text()}"))
        out.append(best_claim(df, s, f"{label}, {s}"))
        out.append(best_after_switch_claim(df, s, f"{label}, {s}"))
        out.append(recall_claim(df, s, f"{label}, {s}"))
    return out


def crawler_claims(df: pd.DataFrame | None) -> list[Claim]:
    if df is None:
        return [("Crawler claims", "not run", "")]
    if has(df, "crippled"):
        means = {m: mean_return(df, "crippled", m) for m in METHODS}
        worst = min(META, key=means.get)
        best = max(PLAIN, key=means.get)
        g = gap(df, "crippled", worst, best)
        out = [("Crawler, crippled: all methods do reasonably and the meta-learned ones better (rule: every mean "
                "> 0, worst meta − best plain > 0, 95% interval)",
                verdict(min(means.values()) > 0 and g.excludes_zero_above()),
                returns_line(df, "crippled") + f"; {worst} − {best} = {g.text()}")]
    else:
        out = [("Crawler, crippled", "not run", "")]
    if has(df, "alternate500"):
        out.append(best_claim(df, "alternate500", "Crawler, alternate500"))
        out.append(best_after_switch_claim(df, "alternate500", "Crawler, alternate500"))
        if not runs(df, "alternate500", "mole").empty:
            out.append(recall_claim(df, "alternate500", "Crawler, alternate500"))
        cont = segment_means(df, "alternate500", "continued", "normal")
        # The paper's trial had three normal periods; a 2000-step alternate500 has two, so the rule
        # takes every later one there is.
        first = segment_per_seed(df, "alternate500", "continued", "normal", 0)
        later = [difference(segment_per_seed(df, "alternate500", "continued", "normal", i), first)
                 for i in range(1, min(len(cont), 3))]
        out.append(("Crawler, alternate500: continued worse on the second and third normal periods than on the "
                    "first (rule: every later normal period − the first < 0, 95% interval)",
                    verdict(bool(later) and all(g.excludes_zero_below() for g in later)),
                    f"continued normal segments {', '.join(fmt(v) for v in cont)}, later − first "
                    f"{'; '.join(g.text() for g in later)}; MOLe's "
                    f"{', '.join(fmt(v) for v in segment_means(df, 'alternate500', 'mole', 'normal'))}"))
        mole = segment_means(df, "alternate500", "mole", "normal")
        grew = difference(segment_per_seed(df, "alternate500", "mole", "normal", -1),
                          segment_per_seed(df, "alternate500", "mole", "normal", 0))
        out.append(("Crawler, alternate500: MOLe improves with repeated exposure (rule: its last normal segment "
                    "− its first > 0, 95% interval)", verdict(len(mole) > 1 and grew.excludes_zero_above()),
                    f"MOLe normal segments {', '.join(fmt(v) for v in mole)}, last − first = {grew.text()}"))
    else:
        out.append(("Crawler, alternate500", "not run", ""))
    if has(df, "walk-turn-cripple"):
        cont = segment_means(df, "walk-turn-cripple", "continued", "normal")
        mole = segment_means(df, "walk-turn-cripple", "mole", "normal")
        close = abs(cont[0] - mole[0]) <= 0.1 * max(abs(mole[0]), 1e-9)
        # "Far lower" as a margin, not a ratio: halving a negative return would make it higher.
        out.append(("Crawler, walk-turn-cripple: first normal segment within 10% between continued and MOLe, "
                    "last one far lower for continued (rule: below MOLe's by at least half its magnitude)",
                    verdict(close and cont[-1] < mole[-1] - 0.5 * abs(mole[-1])),
                    f"first normal: continued {fmt(cont[0])}, MOLe {fmt(mole[0])}; last normal: continued "
                    f"{fmt(cont[-1])}, MOLe {fmt(mole[-1])}"))
    else:
        out.append(("Crawler, walk-turn-cripple", "not run", ""))
    return out


def appendix_runs(root: Path) -> list[tuple[str, pd.DataFrame]]:
    base = root / "appendix"
    paths = sorted(base.glob("*/results.parquet")) if base.exists() else []
    return [(p.parent.name, pd.read_parquet(p)) for p in paths]


def config_of(record: dict) -> dict:
    """The trial config a provenance.json or summary.json record holds ({} if none): summary.json
    stores it as a JSON string, provenance.json as either."""
    config = record.get("config") or {}
    return json.loads(config) if isinstance(config, str) else config


def kept_provenance(run: Path) -> dict:
    """A published run's provenance.json (its first trial's config and the CPU), {} if it has none."""
    kept = run / "provenance.json"
    return json.loads(kept.read_text()) if kept.exists() else {}


def recorded_mixture(run: Path) -> dict | None:
    """The MOLe mixture settings a published run recorded (its provenance.json), None if unrecorded."""
    kept = kept_provenance(run)
    return config_of(kept).get("mixture") if kept else None


def appendix_claims(root: Path) -> list[Claim]:
    found = appendix_runs(root)
    if not found:
        return [("Appendix: more meta-training data gives better test performance", "not run", "")]
    out = []
    for family in sorted({name.split("-iter")[0] for name, _ in found}):
        vals = [(name.split("-iter")[-1], df) for name, df in found if name.startswith(family + "-iter")]
        schedule = vals[0][1]["schedule"].iloc[0]
        methods = [m for m in META if not runs(vals[0][1], schedule, m).empty]
        parts, gains = [], []
        for m in methods:
            series = [mean_return(df, schedule, m) for _, df in vals]
            # The checkpoints run the same seeds, so the last one's return is paired with the first's.
            grew = difference(per_seed(vals[-1][1], schedule, m), per_seed(vals[0][1], schedule, m))
            gains.append(grew)
            parts.append(f"{m}: " + ", ".join(f"iter {it} {fmt(v)}" for (it, _), v in zip(vals, series))
                         + f", last − first = {grew.text()}")
        ok = bool(gains) and all(g.excludes_zero_above() for g in gains)
        mixture = recorded_mixture(root / "appendix" / f"{family}-iter{vals[0][0]}")
        if mixture is not None and mixture != recorded_mixture(root / family):
            parts.append("MOLe's mixture here, not the main runs': "
                         + ", ".join(f"{k}={v}" for k, v in sorted(mixture.items())))
        out.append((f"Appendix ({family}, {schedule}): more meta-training data gives better test performance "
                    f"(rule: every method's last checkpoint − its first > 0, 95% interval)", verdict(ok), "; ".join(parts)))
    return out

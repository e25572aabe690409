"""Tables and the claims table of docs/RESULTS.md from the `mole compare` outputs of reproduce.sh.

Usage: python scripts/results_report.py [RESULTS_DIR]   (default runs/results-paper) > docs/RESULTS.md

Every number printed is computed here from the results.parquet files; a claim whose runs are
missing says "not run".
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from mole_cli.compare import summary_tables

FAMILIES = ("cheetah-slopes", "cheetah-malfunction", "crawler-cripple")
META = ("mole", "kshot", "continued")


def load(root: Path, name: str) -> pd.DataFrame | None:
    path = root / name / "results.parquet"
    return pd.read_parquet(path) if path.exists() else None


def mean_return(df: pd.DataFrame, schedule: str, method: str) -> float:
    return float(df[(df["schedule"] == schedule) & (df["method"] == method)]["return"].mean())


def segment_means(df: pd.DataFrame, schedule: str, method: str, task: str) -> list[float]:
    """Mean return (over seeds) of each segment of ``task``, in schedule order."""
    rows = df[(df["schedule"] == schedule) & (df["method"] == method)]
    if rows.empty:
        return []
    tasks = list(rows["segment_tasks"].iloc[0])
    idx = [i for i, t in enumerate(tasks) if t == task]
    return [float(np.mean([r[i] for r in rows["segment_returns"]])) for i in idx]


def fmt(x: float) -> str:
    return "nan" if not np.isfinite(x) else f"{x:.0f}"


def claims(root: Path) -> list[tuple[str, str, str]]:
    out = []
    slopes, malf, crawl = (load(root, n) for n in FAMILIES)
    if slopes is None:
        out.append(("Terrain: mbrl/mbrl-online poor out of distribution; meta methods similar; MOLe one component", "not run", ""))
    else:
        parts, holds = [], True
        for s in sorted(set(slopes["schedule"])):
            meta = [mean_return(slopes, s, m) for m in META]
            plain = [mean_return(slopes, s, m) for m in ("mbrl", "mbrl-online")]
            holds &= max(plain) < min(meta)
            comps = slopes[(slopes["schedule"] == s) & (slopes["method"] == "mole")]["n_components"]
            parts.append(f"{s}: meta {'/'.join(fmt(v) for v in meta)}, plain {'/'.join(fmt(v) for v in plain)}, "
                         f"MOLe components {comps.min()}-{comps.max()}")
        out.append(("Terrain: mbrl and mbrl-online below every meta-learned method",
                    "yes" if holds else "no", "; ".join(parts)))
    if malf is None or "sign-negative" not in set(malf["schedule"]):
        out.append(("Malfunction claims", "not run", ""))
    else:
        sn = {m: mean_return(malf, "sign-negative", m) for m in ("mole", "kshot", "continued", "mbrl", "mbrl-online")}
        best = max(sn, key=sn.get)
        out.append(("Malfunction, sign-negative: continued does well",
                    "yes" if sn["continued"] >= 0.9 * sn[best] else "no",
                    ", ".join(f"{m} {fmt(v)}" for m, v in sn.items())))
        for s in ("alternate500", "alternate100"):
            if s not in set(malf["schedule"]):
                continue
            first_last = segment_means(malf, s, "continued", "normal")
            r = {m: mean_return(malf, s, m) for m in ("mole", "kshot", "continued", "mbrl", "mbrl-online")}
            mole_rows = malf[(malf["schedule"] == s) & (malf["method"] == "mole")]
            out.append((f"Malfunction, {s}: MOLe best; continued deteriorates; kshot insufficient",
                        "yes" if max(r, key=r.get) == "mole" and first_last and first_last[-1] < first_last[0] else "no",
                        ", ".join(f"{m} {fmt(v)}" for m, v in r.items())
                        + f"; continued normal segments {', '.join(fmt(v) for v in first_last)}"
                        + f"; MOLe matching accuracy {mole_rows['matching_accuracy'].mean():.2f}, "
                          f"components created {mole_rows['components_created'].mean():.1f}"))
    if crawl is None or "crippled" not in set(crawl["schedule"]):
        out.append(("Crawler claims", "not run", ""))
    else:
        r = {m: mean_return(crawl, "crippled", m) for m in ("mole", "kshot", "continued", "mbrl", "mbrl-online")}
        out.append(("Crawler, crippled: meta-learned methods above mbrl",
                    "yes" if min(r[m] for m in META) > max(r["mbrl"], r["mbrl-online"]) else "no",
                    ", ".join(f"{m} {fmt(v)}" for m, v in r.items())))
        cont = segment_means(crawl, "alternate500", "continued", "normal")
        mole = segment_means(crawl, "alternate500", "mole", "normal")
        out.append(("Crawler, alternate500: continued worse on later normal segments; MOLe improves",
                    "yes" if len(cont) > 1 and max(cont[1:]) < cont[0] and len(mole) > 1 and mole[-1] > mole[0] else "no",
                    f"continued normal segments {', '.join(fmt(v) for v in cont)}; MOLe {', '.join(fmt(v) for v in mole)}"))
        cont = segment_means(crawl, "walk-turn-cripple", "continued", "normal")
        mole = segment_means(crawl, "walk-turn-cripple", "mole", "normal")
        if cont and mole:
            close = abs(cont[0] - mole[0]) <= 0.1 * max(abs(mole[0]), 1e-9)
            out.append(("Crawler, walk-turn-cripple: first normal within 10%, last far lower for continued",
                        "yes" if close and cont[-1] < 0.5 * mole[-1] else "no",
                        f"first normal continued {fmt(cont[0])} / MOLe {fmt(mole[0])}; "
                        f"last normal continued {fmt(cont[-1])} / MOLe {fmt(mole[-1])}"))
    appendix = sorted((root / "appendix").glob("*/results.parquet")) if (root / "appendix").exists() else []
    if appendix:
        vals = [(p.parent.name.split("iter")[-1], pd.read_parquet(p)) for p in appendix]
        line = "; ".join(f"iter {it}: MOLe {fmt(mean_return(df, 'alternate500', 'mole'))}" for it, df in vals)
        rising = [mean_return(df, "alternate500", "mole") for _, df in vals]
        out.append(("Appendix: more meta-training data, better test performance",
                    "yes" if all(b >= a for a, b in zip(rising, rising[1:])) else "no", line))
    return out


def main(root: Path) -> None:
    print("# Results: the paper's experiments with paper-preset priors\n")
    print("Generated by `scripts/results_report.py` from the runs of `scripts/reproduce.sh`.\n")
    for name in FAMILIES:
        df = load(root, name)
        if df is None:
            print(f"## {name}\n\nnot run yet\n")
            continue
        for title, headers, rows in summary_tables(df):
            print(f"## {title}\n\n| " + " | ".join(headers) + " |\n|" + "---|" * len(headers))
            for r in rows:
                print("| " + " | ".join(r) + " |")
            print()
    print("## Claims\n\n| claim | reproduced | numbers |\n|---|---|---|")
    for claim, verdict, numbers in claims(root):
        print(f"| {claim} | {verdict} | {numbers} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/results-paper"))

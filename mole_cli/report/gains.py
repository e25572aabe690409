"""The report's section on every method adapting actuator gains instead of the network's weights.

``gains/<family>/`` (beside the main runs' folders) holds one `mole compare` of the five methods
with ``--adapt gains``: each online step moves one gain per actuator on the action the network
sees, and leaves the weights at the prior (docs/results/gains.md). The section prints that
compare's tables, the family's claims judged on its trials, and each method's return with gains
minus its return with network adaptation in the main runs (same schedules, paired over seeds).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from mole_cli.report.claims import (
    FAMILIES,
    kept_provenance,
    malfunction_claims,
    paired_rows,
    runs,
    setting_mismatch,
)
from mole_cli.report.tables import seeds_cell, summary_tables

#: The claim rules judged on the gains trials, per family (the others have no gains runs).
CLAIMS = {"cheetah-malfunction": malfunction_claims}
#: Where reproduce.sh's figures stage writes the gains figures (``gains-<family>-*.png``).
FIGURES = Path("docs/results/paper")  # relative to the repository root, linked from docs/


def figure_lines(family: str, df: pd.DataFrame, figures: Path = FIGURES) -> list[str]:
    """Links to the family's gains figures, each with what it shows."""
    out = []
    for p in sorted(figures.glob(f"gains-{family}-*.png")) if figures.exists() else []:
        kind = p.stem[len(f"gains-{family}-"):]
        schedule = kind.removesuffix("-posteriors")
        if kind.endswith("-posteriors") and not (mole := runs(df, schedule, "mole")).empty:
            first = mole[mole["seed"] == mole["seed"].min()].iloc[0]
            what = (f"MOLe's task posterior on {schedule}, seed {int(first['seed'])}, adapting gains: "
                    f"{int(first['n_components'])} component(s), matching accuracy {first['matching_accuracy']:.2f}")
        else:
            what = "cumulative reward of every method adapting gains, per schedule"
        out.append(f"- [{kind}](results/paper/{p.name}): {what}.")
    return out + [""] if out else []


def settings_text(df: pd.DataFrame) -> str:
    """The online settings the gains trials share, and MOLe's mixture, as one line."""
    first = df.iloc[0]
    text = f"--adapt {first['adapt']} --gain-lr {first['gain_lr']:g} --k {int(first['k'])}"
    mole = df[df["method"] == "mole"]
    if not mole.empty and mole["mixture"].iloc[0]:
        mix = json.loads(mole["mixture"].iloc[0])
        text += "; MOLe's mixture " + ", ".join(f"{k}={v}" for k, v in mix.items())
    return text


def versus_network(df: pd.DataFrame, main: pd.DataFrame) -> list[str]:
    """One row per schedule and method: the return adapting the network (main runs), adapting
    gains, and gains − network paired over seeds."""
    rows = []
    for schedule in [s for s in dict.fromkeys(df["schedule"]) if s in set(main["schedule"])]:
        if off := setting_mismatch(df, main, schedule):
            rows.append(f"| {schedule} | all | not compared: {off} in the main runs | | |")
            continue
        rows += paired_rows(main, df, [schedule])
    return rows


def gains_lines(root: Path, frames: dict[str, pd.DataFrame | None]) -> list[str]:
    """The section's markdown lines ([] when no family has gains runs)."""
    lines = []
    for family in FAMILIES:
        path = root / "gains" / family / "results.parquet"
        if not path.exists():
            continue
        df = pd.read_parquet(path)
        kept, main = kept_provenance(path.parent), frames.get(family)
        lines += [f"\n## {family}, every method adapting actuator gains\n",
                  f"{len(df)} trials ({', '.join(dict.fromkeys(df['schedule']))}; {seeds_cell(df)}; "
                  f"{int(df['steps'].max())} steps), preset {df['preset'].iloc[0]}, planner {df['precision'].iloc[0]}"
                  + (f", CPU {kept['cpu']}" if "cpu" in kept else "") + f"; `{settings_text(df)}`.\n"]
        for title, headers, rows in summary_tables(df):
            lines += [f"### {title.split(' / ')[-1]}, adapting gains\n", "| " + " | ".join(headers) + " |",
                      "|" + "---|" * len(headers), *("| " + " | ".join(r) + " |" for r in rows), ""]
        lines += figure_lines(family, df)
        judge = CLAIMS.get(family)
        if judge is not None:
            claims = [c for c in judge(df, label=f"{family.split('-')[-1].capitalize()}, adapting gains")
                      if c[1] != "not run"]
            lines += ["| claim (on the gains trials) | reproduced | numbers |", "|---|---|---|",
                      *(f"| {c} | {v} | {n} |" for c, v, n in claims), ""]
        if main is not None:
            used, theirs = kept.get("prior_digest", ""), kept_provenance(root / family).get("prior_digest", "")
            rows = versus_network(df, main)
            if rows:
                lines += ["Each method adapting gains against the same method adapting the network (the main "
                          "runs above; mean ± std, upright share in brackets; the difference paired over seeds. "
                          "mbrl never adapts, so its row measures what the two compares' CPU and planner "
                          "precision alone change"
                          + ("" if not used or not theirs or used == theirs else
                             f"; **the main runs used another prior**, digest {theirs[:12]}… against {used[:12]}…")
                          + "):\n",
                          "| schedule | method | network | gains | gains − network (95%) |", "|---|---|---|---|---|",
                          *rows, ""]
    return lines

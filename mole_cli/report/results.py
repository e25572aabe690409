"""docs/RESULTS.md from the `mole compare` outputs of scripts/reproduce.sh: status, tables, claims.

Usage: python -m mole_cli.report.results [RESULTS_DIR]   (default docs/results/paper/data) > docs/RESULTS.md

RESULTS_DIR holds one folder per family with its compare's results.parquet and provenance.json
(the trial config: prior and planner precision), and appendix/<label>/results.parquet. An
optional NOTES.md there (hand-written explanations: why a claim fails, what the runs show that the
tables do not) is appended as the last section, marked as not generated; so is DEVIATIONS.md
(every place the code differs from the paper, with its measurement). ``ablation/<family>/``
holds trials of one schedule per family at the paper's literal run-time settings; the ablation
table sets them beside the same schedule's main runs; ``variants/<family>-<label>/`` holds MOLe
trials with other mixture or online-step settings, set beside the main methods the same way; ``gains/<family>/``
all five methods adapting actuator gains (``report.gains``).
reproduce.sh's figures stage copies them there from runs/, so the report regenerates from
committed files alone. Every number printed is computed here from those files; a claim whose
runs are missing says "not run". Each claim is
its own row, judged by the rule written beside it, so a verdict can be checked by hand. A
comparison is "yes" only when the 95% bootstrap interval of its difference (paired over seeds,
``report.intervals``) excludes the opposite; the interval is printed beside it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from mole_cli.config import FAMILY_TRIAL_SETTINGS
from mole_cli.errors import MoleError
from mole_cli.io.checkpoint import file_digest
from mole_cli.report.analysis import FLIP_AFTER_SWITCH, flips_after_switches
from mole_cli.report.claims import (  # noqa: F401  (re-exported: the report's public names)
    FAMILIES,
    META,
    METHODS,
    PLAIN,
    SCHEDULES,
    Claim,
    appendix_claims,
    appendix_runs,
    best_claim,
    config_of,
    crawler_claims,
    fmt,
    gap,
    has,
    heights_of,
    horizon_text,
    horizons,
    kept_provenance,
    malfunction_claims,
    mean_return,
    paired_cells,
    per_seed,
    recall_claim,
    runs,
    segment_means,
    segment_per_seed,
    setting_mismatch,
    std_return,
    terrain_claims,
    verdict,
)
from mole_cli.report.gains import gains_lines
from mole_cli.report.intervals import difference
from mole_cli.report.tables import seeds_cell, summary_tables
from mole_cli.stages.models import PRIORS_DIR

#: Below this share of upright steps a schedule's returns mostly measure a robot on its back.
UPRIGHT_WARN = 0.5
#: Every cheetah row that plans with a learned model should be upright at least this often.
UPRIGHT_TARGET = 0.9
#: Where reproduce.sh's figures stage writes (linked from docs/RESULTS.md, so relative to docs/).
FIGURES = Path("docs/results/paper")  # relative to the working directory: run from the repository root


def load(root: Path, name: str) -> pd.DataFrame | None:
    path = root / name / "results.parquet"
    return pd.read_parquet(path) if path.exists() else None


def provenance(root: Path, name: str, df: pd.DataFrame, priors: Path = PRIORS_DIR) -> str:
    """One status line: what ran, with which prior and planner precision, and whether that prior
    is still the one shipped in ``priors`` (the trials record the digest of the file they used)."""
    kept = root / name / "provenance.json"
    first = kept if kept.exists() else root / name / df["run_dir"].iloc[0] / "summary.json"
    kept_json = json.loads(first.read_text()) if first.exists() else {}
    cfg = config_of(kept_json)
    wanted = SCHEDULES[name]
    missing = [s for s in wanted if s not in set(df["schedule"])]
    return (f"{len(df)} trials ({', '.join(sorted(set(df['schedule'])))}; {seeds_cell(df)}; "
            f"{int(df['steps'].max())} steps), prior `{Path(cfg.get('prior', '?')).parent.name}/"
            f"{Path(cfg.get('prior', '?')).name}`, planner {cfg.get('precision', '?')}"
            + (f", horizon {horizon_text(h)}" if (h := horizons(df)) else "")
            + (f", heights {'/'.join(sorted(heights_of(df)))}" if _heights_matter(name) else "")
            + (f", CPU {kept_json['cpu']}" if "cpu" in kept_json else "")
            + (f"; not run: {', '.join(missing)}" if missing else "")
            + _superseded(kept_json.get("prior_digest", ""), priors / name / "prior.safetensors"))


def _heights_matter(name: str) -> bool:
    """Whether family ``name`` ("env-family") sets the observed heights' reference in its trials
    (the terrain: elsewhere the ground is flat and the two references agree)."""
    env, _, family = name.partition("-")
    return "heights" in FAMILY_TRIAL_SETTINGS.get((env, family), {})


def _superseded(used: str, shipped: Path) -> str:
    now = file_digest(shipped) if used and shipped.exists() else used
    if now == used:
        return ""
    return (f"; **measured with an earlier prior** (digest {used[:12]}…, the shipped one is now "
            f"{now[:12]}…): rerun these trials to update them")


def caveats(frames: dict[str, pd.DataFrame | None]) -> list[str]:
    out = []
    for name, df in frames.items():
        if df is None or "upright" not in df:
            continue
        for s, sub in df.groupby("schedule", sort=False):
            up = float(sub["upright"].mean())
            per = {m: float(runs(df, s, m)["upright"].mean()) for m in METHODS if not runs(df, s, m).empty}
            low = {m: v for m, v in per.items() if np.isfinite(v) and v < UPRIGHT_TARGET}
            if not low:
                continue
            when = ""
            if "first_flip" in sub and sub["first_flip"].notna().all():
                flips = sub["first_flip"][sub["first_flip"] >= 0]
                if len(flips):
                    when = (f" It first flips at step {int(flips.min())}-{int(flips.max())} (median "
                            f"{flips.median():.0f}) and ends {sub['final_x'].min():.1f}-{sub['final_x'].max():.1f} m "
                            f"from the start.")
            when += _flip_timing(sub, s)
            listed = ", ".join(f"{m} {v:.2f}" for m, v in low.items())
            if np.isfinite(up) and up < UPRIGHT_WARN:
                out.append(f"{name} / {s}: the robot is upright on only {up:.0%} of steps ({listed}); these "
                           f"returns mostly measure locomotion while flipped over.{when}")
            else:
                out.append(f"{name} / {s}: upright below {UPRIGHT_TARGET:.0%} of steps for {listed}.{when}")
    return out


def _flip_timing(sub: pd.DataFrame, schedule: str) -> str:
    """Where the schedule's trials first flip, relative to its task switches (time schedules with
    switches only; terrain segments are positions, which results.parquet does not time)."""
    import tasks

    env, family = sub["env"].iloc[0], sub["family"].iloc[0]
    try:
        sched = tasks.ENVS[env].schedule(schedule, family)
    except (KeyError, MoleError):  # a schedule this code no longer defines: say nothing rather than guess
        return ""
    if sched.axis != "time" or len(sched.segments) < 2 or "first_flip" not in sub or sub["first_flip"].isna().any():
        return ""
    f = flips_after_switches(sub["first_flip"].astype(int).tolist(), [int(b) for b in sched.boundaries()],
                             [seg.task.name for seg in sched.segments])
    if not f["flipped"]:
        return ""
    where = ", ".join(f"{n} in a {t} segment" for t, n in sorted(f["by_task"].items(), key=lambda kv: -kv[1]))
    return (f" Of its {f['trials']} trials {f['flipped']} flip, first {where}; {f['after_switch']} within "
            f"{FLIP_AFTER_SWITCH} steps after a switch (median {f['median_since']:.0f} steps after it)"
            + (": most flips follow a switch." if 2 * f["after_switch"] >= f["flipped"] else "."))


def ablation_lines(root: Path, frames: dict[str, pd.DataFrame | None]) -> list[str]:
    """Paper-literal run-time settings against ours, one schedule per family: mean return ± std of
    each method under both, and ours − paper's with its interval (paired over seeds)."""
    lines, machines = [], []
    for name in FAMILIES:
        paper, ours = load(root / "ablation", name), frames.get(name)
        if paper is None or ours is None:
            continue
        for schedule in sorted(set(paper["schedule"]) & set(ours["schedule"])):
            for m in METHODS:
                if runs(paper, schedule, m).empty or runs(ours, schedule, m).empty:
                    continue
                lines.append(f"| {name} | {schedule} | {m} | {paired_cells(paper, ours, schedule, m)} |")
        cpus = [kept_provenance(d).get("cpu", "?") for d in (root / "ablation" / name, root / name)]
        if cpus[0] != cpus[1]:
            machines.append(f"- {name}: the paper-literal trials ran on {cpus[0]}, ours on {cpus[1]}; the "
                            f"difference also holds what the CPU and the planner's precision change.")
    if not lines:
        return []
    head = ["\n## Ablation: the paper's run-time settings against ours\n",
            "Same shipped priors, same seeds; paper-literal: " + (settings_text(paper_settings(root))
                                                               or "see ablation/*/compare.json") + ". "
            "Return mean ± std (upright share); the difference is ours − paper's.\n",
            "| family | schedule | method | paper-literal | ours | ours − paper (95%) |", "|---|---|---|---|---|---|"]
    return head + lines + ([""] + machines if machines else [])


def variant_lines(root: Path, frames: dict[str, pd.DataFrame | None]) -> list[str]:
    """MOLe with other mixture or online-step settings (``variants/<family>-<label>/``) against the main runs of
    the same schedule and seeds: its return, matching and components, and its return minus each
    meta-learned method's, paired over seeds."""
    base = root / "variants"
    lines = []
    for path in sorted(base.glob("*/results.parquet")) if base.exists() else []:
        label = path.parent.name
        family = next((f for f in FAMILIES if label.startswith(f + "-")), None)
        main_df, df = frames.get(family) if family else None, pd.read_parquet(path)
        if main_df is None:
            continue
        used, main = _prior_digest(path.parent), _prior_digest(root / family)
        for schedule in sorted(set(df["schedule"]) & set(main_df["schedule"])):
            v = runs(df, schedule, "mole")
            if v.empty:
                continue
            if used and main and used != main:
                gaps = (f"not compared: measured with another prior than the main runs (digest {used[:12]}…, "
                        f"main runs {main[:12]}…); rerun the variant")
            elif off := setting_mismatch(df, main_df, schedule):
                gaps = f"not compared: {off} in the main runs; rerun the variant"
            else:
                gaps = "; ".join(f"− {m}: {difference(per_seed(df, schedule, 'mole'), per_seed(main_df, schedule, m)).text()}"
                                 for m in META if not runs(main_df, schedule, m).empty)
            settings = ", ".join(f"{k}={val}" for k, val in json.loads(v["mixture"].iloc[0] or "{}").items())
            adapt = v["adapt"].iloc[0] if "adapt" in v else None  # files before the setting have none
            if isinstance(adapt, str) and adapt != "network":
                settings = f"adapt={adapt}, gain_lr={v['gain_lr'].iloc[0]:g}; {settings}"
            anchor = v["online_anchor"].iloc[0] if "online_anchor" in v else None
            if anchor is not None and anchor > 0:  # --online-anchor, which MOLe's M step takes too
                settings = f"online_anchor={anchor:g}; {settings}"
            lines.append(f"| {family} | {schedule} | `{settings}` | {fmt(mean_return(df, schedule, 'mole'))} ± "
                         f"{fmt(std_return(df, schedule, 'mole'))} | {v['matching_accuracy'].mean():.2f} | "
                         f"{int(v['n_components'].min())}–{int(v['n_components'].max())} | "
                         f"{v['upright'].mean():.2f} | {gaps} |")
    if not lines:
        return []
    return ["\n## MOLe with other mixture settings\n",
            "Same seeds as the main runs; differences are the variant's return minus each "
            "main method's (95% interval, paired over seeds). Settings: `--mixture` keys (`docs/results/detection.md`), "
            "`--adapt` where it is not the network (`docs/results/gains.md`), and `--online-anchor` where it is not 0 "
            "(`docs/results/adaptation.md`).\n",
            "| family | schedule | mixture | return | matching acc. | components | upright | variant − main |",
            "|---|---|---|---|---|---|---|---|"] + lines


def _prior_digest(run: Path) -> str:
    """The digest of the prior a published run used (its provenance.json), or "" when unrecorded."""
    return kept_provenance(run).get("prior_digest", "")


def paper_settings(root: Path) -> dict[str, dict]:
    """The run-time settings each family's ablation compare was given (its compare.json)."""
    out = {}
    for name in FAMILIES:
        path = root / "ablation" / name / "compare.json"
        if path.exists():
            sweep = json.loads(path.read_text())
            keep = {k: sweep.get(k) for k in ("preset", "precision")} | {
                k: v for k, v in (sweep.get("settings") or {}).items() if v is not None}
            if sweep.get("mixture"):
                keep["mixture"] = sweep["mixture"]
            out[name] = keep
    return out


def settings_text(per_family: dict[str, dict]) -> str:
    """The settings every family's ablation shares, then each one that differs, with its families."""
    keys = list(dict.fromkeys(k for s in per_family.values() for k in s))
    parts = []
    for k in keys:
        values = {name: s.get(k) for name, s in per_family.items()}
        if len({json.dumps(v, sort_keys=True) for v in values.values()}) == 1:
            parts.append(f"{k} {next(iter(values.values()))}")
            continue
        groups: dict[str, list[str]] = {}
        for name, v in values.items():
            groups.setdefault(str(v), []).append(name)
        parts.append(f"{k} " + " / ".join(f"{v} ({', '.join(names)})" for v, names in groups.items()))
    return ", ".join(parts)


#: What the paper's figure of the same kind showed, per family (its figure number in brackets).
PAPER_FIGURES = {
    ("cheetah-slopes", "returns"): "the three meta-learned methods alike and above both plain-model "
                                   "baselines on every terrain (Fig. 5)",
    ("cheetah-slopes", "posteriors"): "MOLe keeping one task on changing slopes (Fig. 6)",
    ("cheetah-malfunction", "returns"): "continued best on sign-negative, MOLe best on the alternating "
                                        "schedules (Fig. 7)",
    ("cheetah-malfunction", "posteriors"): "MOLe switching between two tasks with the malfunction and "
                                           "returning to the first (Fig. 8)",
    ("crawler-cripple", "returns"): "MOLe best on the alternating and walk-turn schedules (Fig. 10)",
    ("crawler-cripple", "posteriors"): "MOLe's task switches at the crippled periods (Fig. 11, left)",
    ("crawler-cripple", "cumulative"): "the 500-step pattern in every meta-learned method's cumulative "
                                       "reward, MOLe better each time it meets a task again (Fig. 11, right)",
}


def caption(name: str, kind: str, df: pd.DataFrame) -> str:
    """One line: what the paper's corresponding figure showed, and what this one shows (from ``df``)."""
    schedule = next((s for s in sorted(set(df["schedule"]), key=len, reverse=True) if kind.startswith(s + "-")), None)
    base = "posteriors" if schedule else kind
    paper = PAPER_FIGURES.get((name, base)) or PAPER_FIGURES.get((name, "returns"), "")
    if schedule:
        mole = runs(df, schedule, "mole")
        first = mole[mole["seed"] == mole["seed"].min()]
        ours = (f"MOLe's task posterior on {schedule}, seed {int(first['seed'].iloc[0])}: "
                f"{int(first['n_components'].iloc[0])} component(s), matching accuracy "
                f"{float(first['matching_accuracy'].iloc[0]):.2f} (over the {len(mole)} seeds "
                f"{mole['matching_accuracy'].mean():.2f}, final components "
                f"{', '.join(str(int(c)) for c in mole['n_components'])})")
    elif kind in ("returns", "cumulative"):
        parts = []
        for s in sorted(set(df["schedule"])):
            means = {m: mean_return(df, s, m) for m in METHODS if not runs(df, s, m).empty}
            order = sorted(means, key=means.get, reverse=True)
            parts.append(f"{s}: {' > '.join(order)}")
        ours = "mean return order " + "; ".join(parts)
    elif kind == "training":
        ours = "the shipped prior's meta-training log (validation losses per iteration)"
        paper = "(no corresponding figure in the paper)"
    elif kind == "data-amount":
        ours = "MOLe's return with the priors of successive meta-training iterations"
        paper = "test performance growing with meta-training data (appendix)"
    else:
        ours = kind
    return f"paper: {paper}. Here: {ours}."


def preset_of(root: Path, frames: dict[str, pd.DataFrame | None]) -> str:
    """The preset the main trials ran with (from their results), or "?"."""
    presets = {p for df in frames.values() if df is not None and "preset" in df for p in df["preset"].dropna()}
    return ", ".join(sorted(presets)) or "?"


def main(root: Path, emit: Callable[[str], None] = print) -> None:
    frames = {name: load(root, name) for name in FAMILIES}
    emit(f"# Results: the paper's experiments (trials at preset {preset_of(root, frames)}, shipped priors)\n")
    emit("Generated by `python -m mole_cli.report.results` from the runs of `scripts/reproduce.sh`; every number "
         "below comes from their `results.parquet` files (mean ± sample std over seeds; differences with "
         "95% bootstrap intervals over seeds, paired where the seeds match).\n")
    emit("## Status\n")
    for name, df in frames.items():
        emit(f"- {name}: " + ("not run yet" if df is None else provenance(root, name, df)))
    found = appendix_runs(root)
    emit("- appendix: " + (", ".join(n for n, _ in found) if found else "not run yet"))
    emit("")
    for name, df in frames.items():
        if df is None:
            emit(f"## {name}\n\nnot run yet\n")
            continue
        for title, headers, rows in summary_tables(df):
            emit(f"## {name}: {title.split(' / ')[-1]}\n\n| " + " | ".join(headers) + " |\n|" + "---|" * len(headers))
            for r in rows:
                emit("| " + " | ".join(r) + " |")
            emit("")
        figures = sorted(FIGURES.glob(f"{name}-*.png")) if FIGURES.exists() else []
        if figures:
            emit(f"Figures ({name}):\n")
            for p in figures:
                kind = p.stem[len(name) + 1:]
                emit(f"- [{kind}](results/paper/{p.name}): {caption(name, kind, df)}")
            emit("")
    emit("## Claims\n\n| claim | reproduced | numbers |\n|---|---|---|")
    for claim, v, numbers in (terrain_claims(frames["cheetah-slopes"]) + malfunction_claims(frames["cheetah-malfunction"])
                              + crawler_claims(frames["crawler-cripple"]) + appendix_claims(root)):
        emit(f"| {claim} | {v} | {numbers} |")
    notes = caveats(frames)
    if notes:
        emit("\n## Caveats\n")
        for line in notes:
            emit(f"- {line}")
    for line in ablation_lines(root, frames) + variant_lines(root, frames) + gains_lines(root, frames):
        emit(line)
    deviations = root / "DEVIATIONS.md"
    if deviations.exists():
        emit("\n## Deviations from the paper (hand-written in `DEVIATIONS.md` beside the data, not generated)\n")
        emit(deviations.read_text().rstrip("\n"))
    hand = root / "NOTES.md"
    if hand.exists():
        emit("\n## Notes (hand-written in `docs/results/paper/data/NOTES.md`, not generated)\n")
        emit(hand.read_text().rstrip("\n"))
    emit("")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else FIGURES / "data")

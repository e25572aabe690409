#!/usr/bin/env bash
# The paper's experiments end to end, with the paper preset: every number and figure of
# docs/RESULTS.md comes from these commands.  Stages run in order; name some to run only those:
#
#   scripts/reproduce.sh [train] [ship] [compare] [appendix] [figures] [report]
#
#   train     paper-preset meta-training of the three families (hours each on 2 cores; resumable:
#             rerun the same command after a kill)
#   ship      copy the trained models into mole_cli/priors/ (the package's default priors)
#   compare   3 seeds x 2000-step trials of the five methods on the paper's schedules
#   appendix  MOLe's test performance with the priors of successive meta-training iterations
#   figures   posterior, returns, cumulative-reward and training figures into docs/results/paper/
#   report    docs/RESULTS.md: the tables and the claims table (python -m mole_cli.report.results), from the
#             copies the figures stage keeps in docs/results/paper/data/ (so runs/ may be gone)
#   diagnostics  the numbers of the hand-written notes (docs/results/paper/data/NOTES.md): the
#             planner with the true simulator (python -m mole_cli.diagnostics.locomotion oracle) and the
#             crawler's heading (python -m mole_cli.diagnostics.heading), into docs/results/paper/diagnostics/ (~25 min, one core)
#
# Environment: FAMILIES (space-separated, default all three: cheetah-malfunction cheetah-slopes
# crawler-cripple), WORKERS (compare workers, default 2), SEEDS (default 3), STEPS (default 2000),
# PRECISION (trial planner, default bf16: the published tables used it; with the fp32 re-scoring of
# its 16 finalists it picked the fp32 action on every step measured, at 0.32-0.58 of the fp32 time
# depending on the CPU: docs/results/speed.md; meta-training keeps the preset's fp32).
set -euo pipefail
cd "$(dirname "$0")/.."
MOLE=.venv/bin/mole
WORKERS=${WORKERS:-2}
SEEDS=${SEEDS:-3}
STEPS=${STEPS:-2000}
PRECISION=${PRECISION:-bf16}
FAMILIES=${FAMILIES:-cheetah-malfunction cheetah-slopes crawler-cripple}
STAGES=${*:-train ship compare appendix figures report diagnostics}
RUNS=runs/priors-paper
OUT=runs/results-paper
FIG=docs/results/paper
METHODS=mole,kshot,continued,mbrl,mbrl-online

declare -A SCHEDULES=(
  [cheetah-slopes]=basin,hill,steep,landscape                 # paper Fig. 5, 6
  [cheetah-malfunction]=sign-negative,alternate500,alternate100 # paper Fig. 7, 8
  [crawler-cripple]=crippled,alternate500,walk-turn-cripple     # paper Fig. 10, 11
)

# The appendix experiment's test schedule per family (MOLe only, checkpoints of successive iterations).
declare -A APPENDIX=(
  [cheetah-malfunction]=alternate500
  [cheetah-slopes]=landscape
  [crawler-cripple]=alternate500
)

has() { [[ " $STAGES " == *" $1 "* ]]; }

# Keep a compare's tables and its trial config (prior, precision) in the repository, so the report
# regenerates from committed files: publish RUN_DIR DEST
publish() {
  mkdir -p "$2"
  cp "$1/results.parquet" "$1/summary.md" "$2/"
  local first
  first=$(.venv/bin/python -c 'import sys,pandas as pd; print(pd.read_parquet(sys.argv[1])["run_dir"].iloc[0])' "$1/results.parquet")
  # The trial config, plus the CPU it ran on: bf16/fp32 kernels differ between CPUs, and so do
  # the last bits of every trial (docs/results/speed.md).
  .venv/bin/python - "$1/$first/summary.json" "$2/provenance.json" <<'PY'
import json, sys
summary = json.load(open(sys.argv[1]))
info = open("/proc/cpuinfo").read().splitlines()
cpu = next((l.split(":", 1)[1].strip() for l in info if l.startswith("model name")), "unknown")
flags = next((l.split(":", 1)[1].split() for l in info if l.startswith("flags")), [])
cpu += " with AMX-BF16" if "amx_bf16" in flags else " with AVX512-BF16" if "avx512_bf16" in flags else ""
json.dump({**summary, "cpu": cpu}, open(sys.argv[2], "w"), indent=1, sort_keys=True)
PY
}

if has train; then
  for name in $FAMILIES; do
    $MOLE meta-train --env "${name%%-*}" --family "${name#*-}" --preset paper --seed 0 --out "$RUNS/$name"
  done
fi

if has ship; then
  bash scripts/ship-priors.sh paper
fi

if has compare; then
  for name in $FAMILIES; do
    $MOLE compare --env "${name%%-*}" --schedules "${SCHEDULES[$name]}" --methods "$METHODS" \
      --seeds "$SEEDS" --steps "$STEPS" --workers "$WORKERS" --preset paper --precision "$PRECISION" \
      --prior "$RUNS/$name/prior.safetensors" --plain "$RUNS/$name/mbrl.safetensors" --out "$OUT/$name"
  done
fi

if has appendix; then
  # More meta-training data: MOLe from the priors after iterations 1, 4, 8 and 12.
  for name in $FAMILIES; do
    [[ -n "${APPENDIX[$name]:-}" ]] || continue
    # The checkpoints live in the training run (train stage); shipped priors alone do not have them.
    [[ -f "$RUNS/$name/checkpoints/iter00-prior.safetensors" ]] || { echo "appendix: skip $name (no checkpoints in $RUNS/$name)"; continue; }
    for it in 00 03 07 11; do
      $MOLE compare --env "${name%%-*}" --schedules "${APPENDIX[$name]}" --methods mole --seeds "$SEEDS" \
        --steps "$STEPS" --workers "$WORKERS" --preset paper --precision "$PRECISION" \
        --prior "$RUNS/$name/checkpoints/iter$it-prior.safetensors" \
        --out "$OUT/appendix/$name-iter$it"
    done
  done
fi

if has figures; then
  mkdir -p "$FIG"
  for name in $FAMILIES; do
    [[ -f "$OUT/$name/results.parquet" ]] || continue
    publish "$OUT/$name" "$FIG/data/$name"
    $MOLE plot returns "$OUT/$name/results.parquet" --out "$FIG/$name-returns.png"
    $MOLE plot cumulative "$OUT/$name/trials" --out "$FIG/$name-cumulative.png"
    $MOLE plot training "$RUNS/$name/training_log.parquet" --out "$FIG/$name-training.png"
    IFS=, read -ra scheds <<< "${SCHEDULES[$name]}"
    for s in "${scheds[@]}"; do
      $MOLE plot posteriors "$OUT/$name/trials/${name%%-*}-$s-mole-s0/run.mcap" --out "$FIG/$name-$s-posteriors.png"
    done
  done
fi

if has figures; then
  for name in $FAMILIES; do
    [[ -n "${APPENDIX[$name]:-}" ]] || continue
    compgen -G "$OUT/appendix/$name-iter*/results.parquet" > /dev/null || continue
    for run in "$OUT"/appendix/"$name"-iter*/; do
      publish "$run" "$FIG/data/appendix/$(basename "$run")"
    done
    $MOLE plot data-amount "$OUT"/appendix/"$name"-iter*/results.parquet --out "$FIG/$name-data-amount.png"
  done
fi

if has report; then
  .venv/bin/python -m mole_cli.report.results "$FIG/data" > docs/RESULTS.md
  echo docs/RESULTS.md
fi

if has diagnostics; then
  DIAG=$FIG/diagnostics
  mkdir -p "$DIAG"
  oracle() { .venv/bin/python -m mole_cli.diagnostics.locomotion oracle "$@"; }
  for planner in rs cem; do
    oracle --env cheetah --family slopes --schedule basin --steps 1000 --seeds 1 --planner $planner \
      > "$DIAG/oracle-cheetah-slopes-basin-$planner.txt"
    oracle --env crawler --family cripple --schedule normal --steps 1000 --seeds 1 --planner $planner \
      > "$DIAG/oracle-crawler-normal-$planner.txt"
    oracle --env crawler --family cripple --schedule crippled --steps 1000 --seeds 1 --planner $planner \
      > "$DIAG/oracle-crawler-crippled-$planner.txt"
  done
  if [[ -d "$OUT/crawler-cripple/trials" ]]; then
    .venv/bin/python -m mole_cli.diagnostics.heading "$OUT/crawler-cripple/trials" > "$DIAG/crawler-heading.md"
  fi
  echo "$DIAG"
fi

#!/usr/bin/env bash
# The paper's experiments end to end: every number and figure of docs/RESULTS.md comes from these
# commands.  Stages run in order; name some to run only those:
#
#   scripts/reproduce.sh [train] [ship] [compare] [variants] [gains] [ablation] [appendix] [figures] [report] [diagnostics]
#
#   train     meta-training of the three families at PRESET (about an hour each per core at
#             `full`; resumable: rerun the same command after a kill)
#   ship      copy the trained models into mole_cli/priors/ (the package's default priors)
#   compare   SEEDS x 2000-step trials of the five methods on the paper's schedules, with the
#             shipped priors
#   variants  MOLe with other settings: the paper's mixture and anchored M steps on every schedule,
#             five-step proposals on alternate500 (docs/results/detection.md); ONLY_VARIANTS
#             (space-separated: paper anchored propose5) runs just those
#   gains     every method adapting actuator gains instead of the network's weights (--adapt gains,
#             docs/results/gains.md) on the motor-malfunction family's alternating schedules,
#             MOLe with the change-detecting mixture
#   ablation  the paper's run-time settings (planner, score, online step 0.01, K = 16) on one
#             schedule per family, ABLATION_SEEDS seeds (default 3)
#   appendix  MOLe's test performance with the priors of successive meta-training iterations
#             (the checkpoints ship-priors.sh keeps in artefacts/PRESET/, then the shipped prior),
#             with the paper's mixture (after variants, whose trials it reuses)
#   figures   posterior, returns, cumulative-reward and training figures into docs/results/paper/
#   report    docs/RESULTS.md: the tables and the claims table with 95% bootstrap intervals
#             (python -m mole_cli.report.results), from the copies the figures stage keeps in
#             docs/results/paper/data/ (so runs/ may be gone)
#   diagnostics  the numbers of the hand-written notes (docs/results/paper/data/NOTES.md): the
#             planner with the true simulator (python -m mole_cli.diagnostics.locomotion oracle) and the
#             crawler's heading (python -m mole_cli.diagnostics.heading), into docs/results/paper/diagnostics/
#
# Every stage's wall time is appended to docs/results/paper/data/stage-times.tsv.
#
# Environment: PRESET (default full: the paper's sizes with the settings that work here; `paper`
# is the paper's table literally), FAMILIES (space-separated, default all three:
# cheetah-malfunction cheetah-slopes crawler-cripple), ONLY (comma-separated schedules: run just
# those of each family's list), WORKERS (compare workers, default 2), SEEDS (default 5), STEPS
# (default 2000), PRECISION (trial planner, default auto: bf16 where the CPU multiplies bf16
# natively, fp32 elsewhere, where bf16 is emulated and ~30x slower; bf16 with the fp32 re-scoring of its
# finalists it picked the fp32 action on every step measured: docs/results/speed.md).
set -euo pipefail
cd "$(dirname "$0")/.."
MOLE=.venv/bin/mole
WORKERS=${WORKERS:-2}
SEEDS=${SEEDS:-5}
PRESET=${PRESET:-full}
STEPS=${STEPS:-2000}
PRECISION=${PRECISION:-auto}
FAMILIES=${FAMILIES:-cheetah-malfunction cheetah-slopes crawler-cripple}
STAGES=${*:-train ship compare variants gains ablation appendix figures report diagnostics}  # run in this order
RUNS=runs/priors-$PRESET
OUT=runs/results-$PRESET
FIG=docs/results/paper
METHODS=mole,kshot,continued,mbrl,mbrl-online
# The paper's mixture spelled out over the preset's (the paper's E step on the whole newest K,
# cumulative CRP counts, planning with the lowest-loss component, at most 5 components).
PAPER_MIXTURE=score_window=none,sigma2=1.0,crp_window=none,active_rule=loss

declare -A SCHEDULES=(
  [cheetah-slopes]=basin,hill,steep,landscape                 # paper Fig. 5, 6
  [cheetah-malfunction]=sign-negative,alternate500,alternate100 # paper Fig. 7, 8
  [crawler-cripple]=crippled,alternate500,walk-turn-cripple     # paper Fig. 10, 11
)

# Schedules on which every method also runs adapting actuator gains, and the settings it uses
# (step 3 on the newest 16 transitions, MOLe with the change detector: docs/results/gains.md).
declare -A GAINS=(
  [cheetah-malfunction]=alternate100,alternate500
)
GAINS_SETTINGS="--adapt gains --gain-lr 3 --k 16 --mixture detecting"

# The appendix experiment's test schedule per family (MOLe only, checkpoints of successive iterations).
declare -A APPENDIX=(
  [cheetah-malfunction]=alternate500
  [cheetah-slopes]=landscape
  [crawler-cripple]=alternate500
)

has() { [[ " $STAGES " == *" $1 "* ]]; }

# The schedules of a family, cut to ONLY's when it is set.
schedules() {
  local all=${SCHEDULES[$1]}
  [[ -z "${ONLY:-}" ]] && { echo "$all"; return; }
  local keep=() s
  IFS=, read -ra list <<< "$all"
  for s in "${list[@]}"; do [[ ",$ONLY," == *",$s,"* ]] && keep+=("$s"); done
  (IFS=,; echo "${keep[*]}")
}

TIMES=$FIG/data/stage-times.tsv
timed() {  # timed STAGE FAMILY command...: run it and append its wall seconds to $TIMES
  local stage=$1 family=$2 t0=$SECONDS
  shift 2
  "$@"
  mkdir -p "$(dirname "$TIMES")"
  [[ -f "$TIMES" ]] || printf 'stage\tfamily\tseconds\tpreset\tseeds\tschedules\tdate\n' > "$TIMES"
  printf '%s\t%s\t%d\t%s\t%s\t%s\t%s\n' "$stage" "$family" $((SECONDS - t0)) "$PRESET" "$SEEDS" \
    "${ONLY:-all}" "$(date -u +%FT%TZ)" >> "$TIMES"
}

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
    timed train "$name" $MOLE meta-train --env "${name%%-*}" --family "${name#*-}" --preset "$PRESET" --seed 0 \
      --out "$RUNS/$name"
  done
fi

if has ship; then
  bash scripts/ship-priors.sh "$PRESET"
fi

if has compare; then
  for name in $FAMILIES; do
    scheds=$(schedules "$name")
    [[ -n "$scheds" ]] || continue
    timed compare "$name" $MOLE compare --env "${name%%-*}" --schedules "$scheds" --methods "$METHODS" \
      --seeds "$SEEDS" --steps "$STEPS" --workers "$WORKERS" --preset "$PRESET" --precision "$PRECISION" \
      --out "$OUT/$name"
  done
fi

if has variants; then
  # MOLe with other settings, beside the main runs: the paper's E step (on the whole newest K, the
  # presets' default until the working mixture replaced it) and anchored M steps (--online-anchor,
  # docs/results/adaptation.md, session 40) on every schedule, and five-step proposals with a weak
  # CRP on alternate500 (docs/results/detection.md). Each value is the compare options it adds.
  declare -A VARIANTS=(
    [paper]="--mixture $PAPER_MIXTURE"
    [anchored]="--online-anchor 0.1"
    [propose5]="--mixture score_window=4,sigma2=1,crp_window=none,alpha=0.0001,proposal_steps=5,proposal_window=16,active_rule=posterior"
  )
  EVERY_SCHEDULE=" paper anchored "
  for name in $FAMILIES; do
    scheds=$(schedules "$name")
    [[ -n "$scheds" ]] || continue
    for v in ${ONLY_VARIANTS:-${!VARIANTS[@]}}; do
      vs=$scheds
      if [[ $EVERY_SCHEDULE != *" $v "* ]]; then
        [[ ",$scheds," == *",alternate500,"* ]] || continue
        vs=alternate500
      fi
      # shellcheck disable=SC2086  # the variant's options split into words on purpose
      timed "variant-$v" "$name" $MOLE compare --env "${name%%-*}" --schedules "$vs" --methods mole \
        --seeds "$SEEDS" --steps "$STEPS" --workers "$WORKERS" --preset "$PRESET" --precision "$PRECISION" \
        ${VARIANTS[$v]} --out "$OUT/variants/$name-mole-$v"
    done
  done
fi

if has gains; then
  for name in $FAMILIES; do
    [[ -n "${GAINS[$name]:-}" ]] || continue
    gs=$(ONLY=${ONLY:-} schedules "$name")
    keep=()
    IFS=, read -ra list <<< "${GAINS[$name]}"
    for s in "${list[@]}"; do [[ ",$gs," == *",$s,"* ]] && keep+=("$s"); done
    [[ ${#keep[@]} -gt 0 ]] || continue
    # shellcheck disable=SC2086  # GAINS_SETTINGS is a list of options
    timed gains "$name" $MOLE compare --env "${name%%-*}" --schedules "$(IFS=,; echo "${keep[*]}")" \
      --methods "$METHODS" --seeds "$SEEDS" --steps "$STEPS" --workers "$WORKERS" --preset "$PRESET" \
      --precision "$PRECISION" $GAINS_SETTINGS --out "$OUT/gains/$name"
  done
fi

if has appendix; then
  # MOLe with the paper's mixture (the appendix compares priors, not mixtures; its shipped-prior
  # point is the `paper` variant's trials, reused: run the variants stage first).
  for name in $FAMILIES; do
    [[ -n "${APPENDIX[$name]:-}" ]] || continue
    ckpt=artefacts/$PRESET/$name/checkpoints
    [[ -f "$ckpt/iter00-prior.safetensors" ]] || { echo "appendix: skip $name (no checkpoints in $ckpt)"; continue; }
    for it in 00 03 07 final; do
      prior=$ckpt/iter$it-prior.safetensors
      if [[ $it == final ]]; then
        prior=mole_cli/priors/$name/prior.safetensors
        # The same settings as the `paper` variant's MOLe trials: reuse them (the compare below
        # checks each one's recorded config and skips it).
        mkdir -p "$OUT/appendix/$name-iterfinal/trials"
        for run in "$OUT/variants/$name-mole-paper/trials/${name%%-*}-${APPENDIX[$name]}-mole-s"*; do
          if [[ -f "$run/summary.json" && ! -e "$OUT/appendix/$name-iterfinal/trials/${run##*/}" ]]; then
            cp -r "$run" "$OUT/appendix/$name-iterfinal/trials/"
          fi
        done
      fi
      timed "appendix-iter$it" "$name" $MOLE compare --env "${name%%-*}" --schedules "${APPENDIX[$name]}" \
        --methods mole --seeds "$SEEDS" --steps "$STEPS" --workers "$WORKERS" --preset "$PRESET" \
        --precision "$PRECISION" --prior "$prior" --mixture "$PAPER_MIXTURE" --out "$OUT/appendix/$name-iter$it"
    done
  done
fi

if has ablation; then
  # The paper's run-time settings on one schedule per family: its planner and score (preset
  # paper), its online step 0.01 and window 16, with the same shipped priors.
  for name in $FAMILIES; do
    # The stage-times row records the ablation's own seeds and schedule.
    SEEDS=${ABLATION_SEEDS:-3} ONLY=${APPENDIX[$name]} \
    timed ablation "$name" $MOLE compare --env "${name%%-*}" --schedules "${APPENDIX[$name]}" --methods "$METHODS" \
      --seeds "${ABLATION_SEEDS:-3}" --steps "$STEPS" --workers "$WORKERS" --preset paper --lr 0.01 --k 16 \
      --precision "$PRECISION" --out "$OUT/ablation/$name"
  done
fi

if has figures; then
  mkdir -p "$FIG"
  for name in $FAMILIES; do
    # Variants, the ablation and the gains runs publish on their own, so that rerunning one alone updates it.
    for run in "$OUT"/variants/"$name"-*/ "$OUT/ablation/$name/" "$OUT/gains/$name/"; do
      [[ -f "$run/results.parquet" ]] || continue
      rel=${run#"$OUT"/}
      publish "$run" "$FIG/data/${rel%/}"
      [[ -f "$run/compare.json" ]] && cp "$run/compare.json" "$FIG/data/${rel%/}/"
    done
    [[ -f "$OUT/$name/results.parquet" ]] || continue
    publish "$OUT/$name" "$FIG/data/$name"
    $MOLE plot returns "$OUT/$name/results.parquet" --out "$FIG/$name-returns.png" --force
    $MOLE plot cumulative "$OUT/$name/trials" --out "$FIG/$name-cumulative.png" --force
    $MOLE plot training "mole_cli/priors/$name/training_log.parquet" --out "$FIG/$name-training.png" --force
    IFS=, read -ra scheds <<< "$(schedules "$name")"
    for s in "${scheds[@]}"; do
      $MOLE plot posteriors "$OUT/$name/trials/${name%%-*}-$s-mole-s0/run.mcap" --out "$FIG/$name-$s-posteriors.png" --force
    done
  done
fi

if has figures; then
  for name in $FAMILIES; do
    [[ -f "$OUT/gains/$name/results.parquet" ]] || continue
    $MOLE plot cumulative "$OUT/gains/$name/trials" --out "$FIG/gains-$name-cumulative.png" --force
    IFS=, read -ra scheds <<< "${GAINS[$name]}"
    for s in "${scheds[@]}"; do
      run=$OUT/gains/$name/trials/${name%%-*}-$s-mole-s0/run.mcap
      [[ -f "$run" ]] && $MOLE plot posteriors "$run" --out "$FIG/gains-$name-$s-posteriors.png" --force
    done
  done
  for name in $FAMILIES; do
    [[ -n "${APPENDIX[$name]:-}" ]] || continue
    compgen -G "$OUT/appendix/$name-iter*/results.parquet" > /dev/null || continue
    for run in "$OUT"/appendix/"$name"-iter*/; do
      publish "$run" "$FIG/data/appendix/$(basename "$run")"
    done
    $MOLE plot data-amount "$OUT"/appendix/"$name"-iter*/results.parquet --out "$FIG/$name-data-amount.png" --force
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

#!/usr/bin/env bash
# The trials behind the cheetah-malfunction figures in the issue-4 note: all five methods on
# alternate500 and sign-negative, seeds 0-2, 2000 steps, shipped default-preset models.
# Two single-threaded trials run side by side (2 cores). Summarise with:
#   .venv/bin/python scripts/trial_report.py runs/cheetah-malfunction
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/cheetah-malfunction}
STEPS=${STEPS:-2000}
jobs=()
for schedule in ${SCHEDULES:-alternate500 sign-negative}; do
  for method in mole kshot continued mbrl mbrl-online; do
    for seed in 0 1 2; do
      dir="$OUT/$schedule-$method-s$seed"
      [ -f "$dir/summary.json" ] && continue
      jobs+=("--env cheetah --schedule $schedule --method $method --seed $seed --steps $STEPS --out $dir --force")
    done
  done
done
printf '%s\n' "${jobs[@]}" | MOLE_THREADS=1 MOLE_QUIET=1 xargs -P "${WORKERS:-2}" -L 1 .venv/bin/mole trial > /dev/null

#!/usr/bin/env bash
# The trials behind the cheetah-malfunction figures in the issue-4 note: all five methods on
# alternate500 and sign-negative, seeds 0-2, 2000 steps, shipped default-preset models.
# Single-threaded trials, WORKERS side by side; several instances may run at once (each run is
# claimed with a lock directory, and finished runs are skipped). Summarise with:
#   .venv/bin/mole compare ... prints the same tables (summary.md)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/cheetah-malfunction}
STEPS=${STEPS:-2000}
mkdir -p "$OUT"
run_one() {  # schedule method seed
  local dir="$OUT/$1-$2-s$3"
  [ -f "$dir/summary.json" ] && return 0
  mkdir "$dir.lock" 2>/dev/null || return 0
  MOLE_THREADS=1 MOLE_QUIET=1 .venv/bin/mole trial --env cheetah --schedule "$1" --method "$2" --seed "$3" \
    --steps "$STEPS" --out "$dir" --force > /dev/null || echo "failed: $dir"
  rmdir "$dir.lock"
}
export -f run_one
export OUT STEPS
for schedule in ${SCHEDULES:-alternate500 sign-negative}; do
  for method in ${METHODS:-mole kshot continued mbrl mbrl-online}; do
    for seed in 0 1 2; do echo "$schedule $method $seed"; done
  done
done | xargs -P "${WORKERS:-2}" -L 1 bash -c 'run_one "$@"' _

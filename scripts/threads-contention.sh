#!/usr/bin/env bash
# Torch threads under contention: ms per trial step of a short k-shot cheetah trial (shipped
# prior, the presets' CEM, bf16) with --threads 1, --threads 2 and the default, on an idle machine
# and beside one busy process (a 2-thread torch matmul loop). Rounds alternate A B A B (idle, busy, idle, busy); within a round the
# thread settings run back to back in a rotating order. Prints one line per run, then the medians.
# Usage: scripts/threads-contention.sh [ROUNDS] [STEPS]   (run nothing else meanwhile)
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-2}
STEPS=${2:-150}
OUT=$(mktemp -d)
MOLE=.venv/bin/mole
busy_pid=""
stop_busy() { [ -n "$busy_pid" ] && kill "$busy_pid" 2>/dev/null && wait "$busy_pid" 2>/dev/null; busy_pid=""; }
trap stop_busy EXIT
one() {  # condition, threads setting
  local args=() tag=$2
  [ "$2" != default ] && args=(--threads "$2")
  env -u MOLE_THREADS MOLE_QUIET=1 $MOLE trial --env cheetah --schedule normal --method kshot --steps "$STEPS" \
    --precision bf16 --preset full --out "$OUT/run" --force --json "${args[@]}" \
    | .venv/bin/python -c 'import json,sys; s=json.load(sys.stdin); print(f"{1e3*s[\"wall_s\"]/s[\"steps\"]:.1f}")' \
    | sed "s/^/$1 $tag /"
}
for round in $(seq 1 "$ROUNDS"); do
  for cond in idle busy; do
    if [ "$cond" = busy ]; then
      .venv/bin/python -c 'import torch; torch.set_num_threads(2); a=torch.randn(1024,1024)
while True: a @ a' &
      busy_pid=$!
      sleep 3
    else
      stop_busy
      sleep 1
    fi
    order=(1 2 default)
    shift_by=$(( (round - 1) % 3 ))
    for i in 0 1 2; do one "$cond" "${order[$(( (i + shift_by) % 3 ))]}"; done
  done
done | tee "$OUT/lines.txt"
stop_busy
echo "medians (ms/step):"
.venv/bin/python - "$OUT/lines.txt" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
for cond in ("idle", "busy"):
    cells = {t: statistics.median(float(v) for c, tt, v in rows if c == cond and tt == t) for t in ("1", "2", "default")}
    best = min(cells.values())
    print(f"{cond}: threads 1 {cells['1']:.1f}, threads 2 {cells['2']:.1f}, default {cells['default']:.1f}"
          f"  (default / best = {cells['default'] / best:.2f})")
PY

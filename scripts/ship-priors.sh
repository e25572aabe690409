#!/usr/bin/env bash
# Copy finished meta-train runs into the package as its shipped priors, with their training
# logs, the exact command that made them and a per-iteration validation table (TRAINING.md).
# For the paper-size presets (full, paper) it also keeps the checkpoints the appendix experiment
# uses (iterations 1, 4 and 8; the last is in the log) in artefacts/PRESET/<name>/checkpoints/.
# A run still in progress ships with ALLOW_UNFINISHED=1 (its selected prior so far; TRAINING.md says so).
# Usage: scripts/ship-priors.sh [PRESET]
set -euo pipefail
cd "$(dirname "$0")/.."
PRESET=${1:-full}
for run in runs/priors-$PRESET/*/; do
  name=$(basename "$run")
  [ -f "$run/state.json" ] || { echo "skip $name: unfinished"; continue; }
  if [ "${ALLOW_UNFINISHED:-0}" != 1 ]; then
    .venv/bin/python -c 'import json,sys; s=json.load(open(sys.argv[1])); sys.exit(s["completed_iterations"] < s["config"]["iterations"])' \
      "$run/state.json" || { echo "skip $name: unfinished"; continue; }
  fi
  dest=mole_cli/priors/$name
  mkdir -p "$dest"
  # Reshipping the same run keeps the hand-written run notes of its TRAINING.md; a new run drops them.
  notes=()
  if cmp -s "$run/prior.safetensors" "$dest/prior.safetensors" && [ -f "$dest/TRAINING.md" ]; then
    cp "$dest/TRAINING.md" "$dest/.TRAINING.md.old"
    notes=("$dest/.TRAINING.md.old")
  fi
  cp "$run/prior.safetensors" "$run/mbrl.safetensors" "$run/training_log.parquet" "$dest/"
  .venv/bin/python -m mole_cli.report.training_md "$run" "${notes[@]}" > "$dest/TRAINING.md"
  rm -f "$dest/.TRAINING.md.old"
  if [ "$PRESET" = paper ] || [ "$PRESET" = full ]; then
    mkdir -p "artefacts/$PRESET/$name/checkpoints"
    for it in 00 03 07; do
      [ -f "$run/checkpoints/iter$it-prior.safetensors" ] && cp "$run/checkpoints/iter$it-prior.safetensors" "artefacts/$PRESET/$name/checkpoints/"
    done
  fi
  echo "shipped $name"
done

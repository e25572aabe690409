#!/usr/bin/env bash
# Copy finished meta-train runs into the package as its shipped priors, with their training
# logs and the exact command that made them.  Usage: scripts/ship-priors.sh [PRESET]
set -euo pipefail
cd "$(dirname "$0")/.."
PRESET=${1:-default}
for run in runs/priors-$PRESET/*/; do
  name=$(basename "$run")
  [ -f "$run/state.json" ] || { echo "skip $name: unfinished"; continue; }
  .venv/bin/python -c 'import json,sys; s=json.load(open(sys.argv[1])); sys.exit(s["completed_iterations"] < s["config"]["iterations"])' \
    "$run/state.json" || { echo "skip $name: unfinished"; continue; }
  dest=mole_cli/priors/$name
  mkdir -p "$dest"
  cp "$run/prior.safetensors" "$run/mbrl.safetensors" "$run/training_log.parquet" "$dest/"
  .venv/bin/python - "$run/state.json" "$dest/TRAINING.md" <<'PY'
import json, sys
state = json.load(open(sys.argv[1]))
cfg = state["config"]
with open(sys.argv[2], "w") as f:
    f.write(f"# {cfg['env']}-{cfg['family']} ({cfg['preset']} preset)\n\n")
    f.write("Made by:\n\n```\n" + state["command"] + "\n```\n\n")
    f.write(f"Finished iterations: {state['completed_iterations']}\n\n")
    f.write("Resolved config:\n\n```json\n" + json.dumps(cfg, indent=2, sort_keys=True) + "\n```\n")
PY
  echo "shipped $name"
done

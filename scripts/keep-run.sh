#!/usr/bin/env bash
# Keep what an unfinished meta-train run needs to resume, outside runs/ (which does not survive a
# fresh checkout): state.json, training_log.parquet, data/, the last finished iteration's
# checkpoints, and every iteration's prior (checkpoint selection scores them all).
# Usage: scripts/keep-run.sh RUN_DIR DEST      Resume: cp -r DEST RUN_DIR, then rerun the command
#        in DEST/state.json.
set -euo pipefail
run=${1:?run dir}; dest=${2:?destination}
[ -f "$run/state.json" ] || { echo "error: $run has no state.json (no finished iteration)" >&2; exit 2; }
done_its=$(.venv/bin/python -c 'import json,sys; print(json.load(open(sys.argv[1]))["completed_iterations"])' "$run/state.json")
last=$(printf '%02d' $((done_its - 1)))
mkdir -p "$dest/checkpoints" "$dest/data"
cp "$run/state.json" "$run/training_log.parquet" "$dest/"
cp "$run"/data/*.parquet "$dest/data/"
cp "$run"/checkpoints/iter*-prior.safetensors "$dest/checkpoints/"
cp "$run/checkpoints/iter$last-mbrl.safetensors" "$dest/checkpoints/"
echo "kept $run ($done_its iterations) in $dest"

#!/usr/bin/env bash
# The exact commands behind the priors shipped in mole_cli/priors/ (full preset, seed 0).
# Each run writes into runs/priors/ENV-FAMILY; copy prior.safetensors, mbrl.safetensors and
# training_log.parquet into mole_cli/priors/ENV-FAMILY/ afterwards (scripts/ship-priors.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
PRESET=${PRESET:-full}
for pair in cheetah:malfunction cheetah:slopes crawler:cripple; do
  env=${pair%%:*}; family=${pair##*:}
  .venv/bin/mole meta-train --env "$env" --family "$family" --preset "$PRESET" --seed 0 \
    --out "runs/priors-$PRESET/$env-$family"
done

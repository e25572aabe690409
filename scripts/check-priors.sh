#!/usr/bin/env bash
# The measurements behind docs/results/locomotion.md and docs/results/adaptation.md, on the shipped
# priors (mole_cli/priors/ENV-FAMILY): for each family, the plain model's locomotion on its normal
# task, its ranking correlation, one-step adaptation on held-out tasks, and k-shot against the
# unadapted prior in closed loop; then continued and MOLe on sign-negative. Two jobs at a time,
# one torch thread each. Outputs: docs/results/{locomotion,adaptation}/*.json and .txt.
# Environment: SEEDS (default 3), STEPS (default 2000), TASKS (closed-loop tasks, default 3),
# CL_SEEDS and CL_STEPS (closed loop; default SEEDS and STEPS), FAMILIES (default all three),
# PRECISION (planner, default bf16), SIGN_NEGATIVE (default 1: also the sign-negative sweep),
# HO_TASKS (held-out tasks, default 12). The planner is the presets' (CEM) throughout.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
SEEDS=${SEEDS:-3}
STEPS=${STEPS:-2000}
TASKS=${TASKS:-3}
PRECISION=${PRECISION:-auto}
CL_SEEDS=${CL_SEEDS:-$SEEDS}
CL_STEPS=${CL_STEPS:-$STEPS}
SIGN_NEGATIVE=${SIGN_NEGATIVE:-1}
HO_TASKS=${HO_TASKS:-12}
FAMILIES=${FAMILIES:-cheetah-malfunction cheetah-slopes crawler-cripple}
LOC=docs/results/locomotion
ADA=docs/results/adaptation
mkdir -p "$LOC" "$ADA"
export MOLE_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl}
declare -A NORMAL=([cheetah-malfunction]=normal [cheetah-slopes]=flat [crawler-cripple]=normal)

for fam in $FAMILIES; do
  env=${fam%%-*}; family=${fam#*-}; dir=mole_cli/priors/$fam
  (
    $PY -m mole_cli.diagnostics.locomotion model --env "$env" --family "$family" --model "$dir/mbrl.safetensors" \
      --schedule "${NORMAL[$fam]}" --steps "$STEPS" --seeds "$SEEDS" --precision "$PRECISION" \
      --json "$LOC/plain-$fam.json" > "$LOC/plain-$fam.txt"
    $PY -m mole_cli.diagnostics.locomotion ranking --env "$env" --family "$family" --model "$dir/mbrl.safetensors" \
      --json "$LOC/ranking-$fam.json" > "$LOC/ranking-$fam.txt"
  ) &
  (
    $PY -m mole_cli.diagnostics.adaptation held-out --env "$env" --family "$family" --prior "$dir/prior.safetensors" \
      --plain "$dir/mbrl.safetensors" --tasks "$HO_TASKS" --precision "$PRECISION" --json "$ADA/held-out-$fam.json" > "$ADA/held-out-$fam.txt"
    $PY -m mole_cli.diagnostics.adaptation closed-loop --env "$env" --family "$family" --prior "$dir/prior.safetensors" \
      --tasks "$TASKS" --seeds "$CL_SEEDS" --steps "$CL_STEPS" --precision "$PRECISION" \
      --json "$ADA/closed-loop-$fam.json" > "$ADA/closed-loop-$fam.txt"
  ) &
  wait
done

if [ "$SIGN_NEGATIVE" = 1 ] && [[ " $FAMILIES " == *" cheetah-malfunction "* ]]; then
  .venv/bin/mole compare --env cheetah --schedules sign-negative --methods continued,mole --seeds "$SEEDS" \
    --steps "$STEPS" --workers 2 --precision "$PRECISION" --out runs/checks/sign-negative > "$ADA/sign-negative.txt"
  cp runs/checks/sign-negative/results.parquet "$ADA/sign-negative-results.parquet"
fi

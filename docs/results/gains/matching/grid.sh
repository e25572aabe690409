#!/usr/bin/env bash
# Replays of MOLe's own alternate500 streams under --adapt gains (K 16, gain step 3) through the
# trial preset's mixture with one setting changed at a time: how the CRP forgets, the change
# detector, the proposal's steps. One process per stream, 1 torch thread each.
# usage: [ROUND=2] bash docs/results/gains/matching/grid.sh RUN_DIR... (each with steps.parquet)
set -euo pipefail
here=$(dirname "$0")
prior=mole_cli/priors/cheetah-malfunction/prior.safetensors
base="max_components=5,score_window=4,sigma2=4,active_rule=posterior"
replay() {  # RUN TAG GRID
  OMP_NUM_THREADS=1 python -m mole_cli.diagnostics.detection "$1" --prior $prior \
    --adapt gains --gain-lr 3 --k 16 --mixture "$base" --grid "$3" --trace \
    --json "$here/grid-$(basename "$1")-$2.json" > "$here/grid-$(basename "$1")-$2.log" 2>&1
}
round=${ROUND:-1}
for run in "$@"; do
  if [ "$round" = 1 ]; then  # how the CRP forgets x the detector x the proposal's steps
    ( replay "$run" window "crp_window=100;crp_forget=clear|slide;detector=none|cusum;proposal_steps=1|5"
      replay "$run" cumulative "crp_window=none;detector=none|cusum;proposal_steps=1|5" ) &
  elif [ "$round" = 3 ]; then  # round 3, the sharper likelihood: a smaller CRP alpha against near-copies
    replay "$run" r3 "detector=cusum;sigma2=1;proposal_steps=10;crp_window=none;alpha=0.1|0.01" &
  else  # round 2, with the detector: a sharper likelihood (sigma2 1) and more proposal steps
    ( replay "$run" r2-window "detector=cusum;crp_window=100;crp_forget=clear|slide;sigma2=1|4;proposal_steps=10"
      replay "$run" r2-cumulative "detector=cusum;crp_window=none;sigma2=1|4;proposal_steps=10"
      replay "$run" r2-sigma1 "detector=cusum;proposal_steps=5;sigma2=1;crp_window=100|none;crp_forget=slide" ) &
  fi
done
wait

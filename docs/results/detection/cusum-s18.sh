#!/usr/bin/env bash
# Cheetah-malfunction alternate500 replays (session 17's fresh k-shot pilot, seed 0) with the CUSUM detector.
cd /work/main
P=mole_cli/priors/cheetah-malfunction/prior.safetensors; R=/work/exp/s17/pilot-kshot; O=/work/exp/s18/det
export MOLE_THREADS=1
.venv/bin/python -m mole_cli.diagnostics.detection $R --prior $P --trace --json $O/final-a.json \
  --mixture "max_components=5,crp_window=100,active_rule=posterior,score_window=4,sigma2=4" --grid "detector=none|cusum"
.venv/bin/python -m mole_cli.diagnostics.detection $R --prior $P --trace --json $O/final-b.json \
  --mixture "max_components=5,active_rule=posterior,score_window=16,detector=cusum" --grid "crp_window=100|none;sigma2=4|16;cusum_threshold=20|60"

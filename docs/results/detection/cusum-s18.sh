#!/usr/bin/env bash
# Cheetah-malfunction alternate500 replays (session 17's fresh k-shot pilot, seed 0) with the CUSUM detector.
cd /work/main
# RUN: a k-shot alternate500 trial directory (session 17: mole trial --method kshot --schedule alternate500 --seed 0, shipped prior)
P=mole_cli/priors/cheetah-malfunction/prior.safetensors; R=${1:-/work/exp/s17/pilot-kshot}; O=${2:-.}
export MOLE_THREADS=1
.venv/bin/python -m mole_cli.diagnostics.detection $R --prior $P --trace --json $O/final-a.json \
  --mixture "max_components=5,crp_window=100,active_rule=posterior,score_window=4,sigma2=4" --grid "detector=none|cusum"
.venv/bin/python -m mole_cli.diagnostics.detection $R --prior $P --trace --json $O/final-b.json \
  --mixture "max_components=5,active_rule=posterior,score_window=16,detector=cusum" --grid "crp_window=100|none;sigma2=4|16;cusum_threshold=20|60"

# The CUSUM on the error relative to the prior's (cusum_relative), rows in det-cusum-relative-s18.json.
.venv/bin/python -m mole_cli.diagnostics.detection $R --prior $P --trace --json $O/relative.json \
  --mixture "max_components=5,active_rule=posterior,score_window=16,sigma2=4,detector=cusum,cusum_relative=true" --grid "crp_window=none|100;cusum_threshold=20|60"

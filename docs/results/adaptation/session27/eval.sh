#!/usr/bin/env bash
# Evaluate the shipped crawler-cripple files: two one-thread lanes on the two cores.
# As run in session 27 (paths of that machine). The closing closed-loop step was stopped for time:
# it wrote nothing. The two compare outputs were concatenated into alternate500-results.parquet,
# which gaps.py reads.
set -uo pipefail
cd /work/main
export MOLE_THREADS=1 MUJOCO_GL=egl
PY=.venv/bin/python; D=mole_cli/priors/crawler-cripple; LOC=docs/results/locomotion/session27; ADA=docs/results/adaptation/session27
mkdir -p $LOC $ADA
(
  date; time .venv/bin/mole compare --env crawler --schedules alternate500 --methods mole,continued,kshot --seeds 3 --steps 2000 \
    --workers 1 --threads 1 --preset full --precision auto --out /work/runs/alt500-a > $ADA/alternate500-a.txt 2>&1; date
) > /work/runs/laneA.log 2>&1 &
(
  date
  time $PY -m mole_cli.diagnostics.adaptation held-out --env crawler --family cripple --prior $D/prior.safetensors --plain $D/mbrl.safetensors \
    --tasks 12 --precision fp32 --json $ADA/held-out-crawler-cripple.json > $ADA/held-out-crawler-cripple.txt 2>&1; date
  time $PY -m mole_cli.diagnostics.locomotion model --env crawler --family cripple --model $D/mbrl.safetensors --schedule normal --steps 2000 \
    --seeds 1 --precision fp32 --json $LOC/plain-crawler-cripple.json > $LOC/plain-crawler-cripple.txt 2>&1; date
  time $PY -m mole_cli.diagnostics.locomotion ranking --env crawler --family cripple --model $D/mbrl.safetensors \
    --json $LOC/ranking-crawler-cripple.json > $LOC/ranking-crawler-cripple.txt 2>&1; date
  time .venv/bin/mole compare --env crawler --schedules alternate500 --methods mbrl,mbrl-online --seeds 3 --steps 2000 \
    --workers 1 --threads 1 --preset full --precision auto --out /work/runs/alt500-b > $ADA/alternate500-b.txt 2>&1; date
  time $PY -m mole_cli.diagnostics.adaptation closed-loop --env crawler --family cripple --prior $D/prior.safetensors \
    --tasks 3 --seeds 1 --steps 2000 --precision fp32 --json $ADA/closed-loop-crawler-cripple.json > $ADA/closed-loop-crawler-cripple.txt 2>&1; date
) > /work/runs/laneB.log 2>&1 &
wait

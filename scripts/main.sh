#!/usr/bin/env bash
# The main job: one MOLe online-adaptation trial of the half-cheetah with motor malfunctions
# alternating every 500 steps (2000 steps), using the prior that ships with the package.
# Each run gets its own output directory under runs/main/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
export MUJOCO_GL=egl
exec .venv/bin/mole trial --env cheetah --schedule alternate500 --method mole \
  --out "runs/main/$(date +%Y%m%d-%H%M%S)" "$@"

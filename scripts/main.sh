#!/usr/bin/env bash
# The main job: one MOLe online-adaptation trial of the half-cheetah with motor malfunctions
# alternating every 500 steps, using the prior that ships with the package.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
export MUJOCO_GL=egl
exec .venv/bin/mole trial --env cheetah --schedule alternate500 "$@"

#!/usr/bin/env bash
# The test suite: every default test plus a short form of the slow-marked ones (MOLE_SLOW_SHORT
# shrinks them), in one pytest run. Full slow tests: .venv/bin/python -m pytest -m slow
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
export MUJOCO_GL=egl
MOLE_SLOW_SHORT=1 exec .venv/bin/python -m pytest -q -m "slow or not slow" "$@"

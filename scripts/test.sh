#!/usr/bin/env bash
# The test suite: the default (fast) tests, then a short form of the slow-marked ones.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
export MUJOCO_GL=egl
.venv/bin/python -m pytest -q
# Short form of the slow tests (MOLE_SLOW_SHORT shrinks them); exit 5 = none collected.
set +e
MOLE_SLOW_SHORT=1 .venv/bin/python -m pytest -q -m slow
rc=$?
set -e
if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi

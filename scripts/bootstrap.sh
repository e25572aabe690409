#!/usr/bin/env bash
# Create (or reuse) the project virtual environment in .venv and install mole into it.
# torch==2.13.0 goes first: this machine kind has its CPU build on disk, while an open `torch`
# requirement resolved from scratch would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
want="$(cat pyproject.toml scripts/bootstrap.sh | sha256sum | cut -c1-16)"
if [ "$(cat .venv/.mole-stamp 2>/dev/null || true)" != "$want" ]; then
  .venv/bin/python -m pip install -q --disable-pip-version-check torch==2.13.0
  .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[test]"
  echo "$want" > .venv/.mole-stamp
fi

#!/usr/bin/env bash
# The Python package's tests: builds the wheel (maturin, through pip), installs it in a fresh
# virtual environment with pytest, and runs plugins/cavenav_py/tests.
#
# Usage: tools/test_python.sh [pytest arguments]
# Environment: PYTHON (default python3), VENV (default target/python-venv; reused when present),
# CARGO_TARGET_DIR (as for cargo).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${VENV:-target/python-venv}
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
VENV=$(cd "$VENV" && pwd)
"$VENV/bin/python" -m pip install -q --upgrade pip
# pip builds the wheel with maturin (the PEP 517 backend of pyproject.toml) from the registries.
# --force-reinstall: a venv kept from an earlier run gets this checkout's build.
"$VENV/bin/python" -m pip install -q --force-reinstall ./plugins/cavenav_py pytest
cd plugins/cavenav_py
# Run from the crate, not the source tree's python/ folder, so the installed package is tested.
"$VENV/bin/python" -m pytest -q -W error::DeprecationWarning tests "$@"

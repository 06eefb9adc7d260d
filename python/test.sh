#!/usr/bin/env bash
# Build the Python package into a virtual environment of its own and run its tests:
#   python/test.sh            (the venv is target/python-venv, kept between runs)
# Needs python3 (with venv) and the registries (PyPI for maturin, numpy, gymnasium, pytest, ray).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
venv="${SYLVA_PYTHON_VENV:-$root/target/python-venv}"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check "maturin>=1.16,<2" "numpy>=1.24" "gymnasium>=1.0" "pytest>=8" "ray>=2.40"
# Built in the workspace's target folder, so the crates cargo test built are reused.
export CARGO_TARGET_DIR="$root/target"
(cd "$here" && VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" maturin develop --release -q)
cd "$here" && "$venv/bin/python" -m pytest -q tests "$@"

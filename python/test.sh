#!/usr/bin/env bash
# Build the Python package into a virtual environment of its own and run its tests:
#   python/test.sh                       maturin builds and installs the package (editable)
#   python/test.sh --prebuilt LIB [ARGS]  the extension module LIB (the workspace's build of the
#                                        sylva-python crate) with the package's Python files,
#                                        staged beside LIB; what `cargo test` runs (tests/python.rs)
# The venv is target/python-venv (kept between runs). Needs python3 (with venv) and the
# registries (PyPI for maturin, numpy, gymnasium, pytest, ray, onnxruntime).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
venv="${SYLVA_PYTHON_VENV:-$root/target/python-venv}"
py="${PYTHON:-python3}"
prebuilt=""
if [ "${1:-}" = "--prebuilt" ]; then
  prebuilt="$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"
  shift 2
fi
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
pip=("$venv/bin/python" -m pip install -q --disable-pip-version-check)
if [ -n "$prebuilt" ]; then
  "${pip[@]}" "numpy>=1.24" "gymnasium>=1.0" "pytest>=8" "ray>=2.40" "onnxruntime==1.32.0"
  stage="$(dirname "$prebuilt")/python-pkg"
  rm -rf "$stage" && mkdir -p "$stage/sylva"
  cp "$here"/sylva/*.py "$here"/sylva/*.pyi "$here"/sylva/py.typed "$stage/sylva/"
  cp "$prebuilt" "$stage/sylva/_sylva.abi3.so"
  # Ahead of an editable install of the package in the venv; Ray's workers inherit it. The
  # tests run from the stage, so that the current directory's `sylva` is this one too.
  export PYTHONPATH="$stage${PYTHONPATH:+:$PYTHONPATH}"
  cd "$stage" && exec "$venv/bin/python" -m pytest -q -p no:cacheprovider --rootdir "$here" "$here/tests" "$@"
else
  "${pip[@]}" "maturin>=1.16,<2" "numpy>=1.24" "gymnasium>=1.0" "pytest>=8" "ray>=2.40" "onnxruntime==1.32.0"
  # Built in the workspace's target folder, so the crates cargo built are reused.
  export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
  (cd "$here" && VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" maturin develop --release -q)
fi
cd "$here" && "$venv/bin/python" -m pytest -q tests "$@"

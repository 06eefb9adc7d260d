#!/usr/bin/env bash
# The Stable-Baselines3 tests (python/tests/test_sb3.py: SB3's check_env on the uint8 task,
# sylva.sb3 against the vector env, MaskablePPO through sylva.sb3). SB3 needs torch, about 3 GB
# from PyPI, so they run here, in a virtual environment of their own (target/sb3-venv, kept
# between runs), and not in the workspace's test command:
#   python/test-sb3.sh                    maturin builds the package into that venv
#   python/test-sb3.sh --prebuilt LIB     the workspace's build of the sylva-python crate
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
export SYLVA_PYTHON_VENV="${SYLVA_PYTHON_VENV:-$(dirname "$here")/target/sb3-venv}"
[ -x "$SYLVA_PYTHON_VENV/bin/python" ] || "${PYTHON:-python3}" -m venv "$SYLVA_PYTHON_VENV"
"$SYLVA_PYTHON_VENV/bin/python" -m pip install -q --disable-pip-version-check \
  "stable-baselines3>=2.9,<3" "sb3-contrib>=2.9,<3"
if [ "${1:-}" = "--prebuilt" ]; then
  exec "$here/test.sh" --prebuilt "$2" -k sb3 "${@:3}"
fi
exec "$here/test.sh" -k sb3 "$@"

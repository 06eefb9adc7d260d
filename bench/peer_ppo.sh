#!/usr/bin/env bash
# The peer learner (bench/peer_ppo.py): sb3-contrib's MaskablePPO on sylva's envs through
# sylva.sb3, trained for a fixed wall-clock and evaluated by sylva's evaluator. Makes the venv
# target/sb3-venv the first time (pinned stable-baselines3 and sb3-contrib from PyPI, with torch:
# about 6 GB, several minutes) and builds the sylva extension module; the arguments go to
# peer_ppo.py:
#   bash bench/peer_ppo.sh train --task quality-2d-long-frontier \
#       --observation '{"dtype": "uint8", "time_channel": true, "frontier_channel": true}' \
#       --seconds 2861 --out runs/ppo-q2d-long
#   bash bench/peer_ppo.sh select --run runs/ppo-q2d-long --task quality-2d-long \
#       --seeds $(seq -s, 501 520) --out runs/ppo-q2d-long/validation
#   bash bench/peer_ppo.sh eval --run runs/ppo-q2d-long --model runs/ppo-q2d-long/checkpoints/ppo-T.zip \
#       --task quality-2d-long --seeds $(seq -s, 1001 1050) --out runs/ppo-q2d-long/heldout
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
VENV=$ROOT/target/sb3-venv
SB3_VERSION=2.9.2
if ! "$VENV/bin/python" -c "import sb3_contrib, stable_baselines3, sys; sys.exit(sb3_contrib.__version__ != '$SB3_VERSION' or stable_baselines3.__version__ != '$SB3_VERSION')" 2>/dev/null; then
  echo "making $VENV (stable-baselines3==$SB3_VERSION, sb3-contrib==$SB3_VERSION)" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check \
    "stable-baselines3==$SB3_VERSION" "sb3-contrib==$SB3_VERSION" "gymnasium>=1.0"
fi
(cd "$ROOT" && cargo build --release -q -p sylva-python)
# The extension module with the package's Python files, as python/test.sh --prebuilt stages them.
STAGE=$ROOT/target/release/peer-ppo-pkg
rm -rf "$STAGE" && mkdir -p "$STAGE/sylva"
cp "$ROOT"/python/sylva/*.py "$ROOT"/python/sylva/*.pyi "$ROOT"/python/sylva/py.typed "$STAGE/sylva/"
cp "$ROOT/target/release/lib_sylva.so" "$STAGE/sylva/_sylva.abi3.so"
PYTHONPATH="$STAGE${PYTHONPATH:+:$PYTHONPATH}" exec "$VENV/bin/python" "$ROOT/bench/peer_ppo.py" "$@"

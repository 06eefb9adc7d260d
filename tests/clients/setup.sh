#!/usr/bin/env bash
# The virtual environment of tests/clients.rs: the Python libraries that write robot data and
# onnx + onnxruntime, which check the policies' ONNX files
# (pinned), installed from PyPI into VENV (default target/clients-venv) once.
set -euo pipefail
venv=${1:-target/clients-venv}
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import rosbags, mcap_ros2, pypcd4, laspy, plyfile, onnx, onnxruntime" 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check \
    numpy==2.4.6 rosbags==0.11.9 mcap-ros2-support==0.6.0 mcap==1.6.0 pypcd4==1.5.1 laspy==2.7.0 plyfile==1.1.5 \
    onnx==1.24.0 onnxruntime==1.32.0
fi
echo "$venv/bin/python"

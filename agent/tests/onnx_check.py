"""The ONNX files of agent/tests/onnx.rs run by onnxruntime against burn's outputs.

    python onnx_check.py DIR N

DIR holds representation.onnx, dynamics.onnx, prediction.onnx, policy-less: the inputs
(observation, action, latent) and burn's outputs as raw little-endian float32 files NAME.f32
of N rows each. Every file passes onnx.checker.check_model; each output equals burn's within
1e-5 (absolute). Prints the largest difference per output.
"""

import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort

d, n = Path(sys.argv[1]), int(sys.argv[2])


def load(name):
    return np.fromfile(d / f"{name}.f32", dtype="<f4").reshape(n, -1)


worst = {}
for file, feeds, outputs in [
    ("representation.onnx", ["observation"], ["latent"]),
    ("dynamics.onnx", ["latent", "action"], ["next_latent", "reward_logits"]),
    ("prediction.onnx", ["latent"], ["policy_logits", "value_logits"]),
]:
    onnx.checker.check_model(onnx.load(d / file), full_check=True)
    s = ort.InferenceSession(str(d / file), providers=["CPUExecutionProvider"])
    shapes = {i.name: i.shape for i in s.get_inputs()}
    inputs = {k: load(k).reshape([n] + list(shapes[k][1:])) for k in feeds}
    got = s.run(outputs, inputs)
    for name, y in zip(outputs, got):
        delta = float(np.abs(y.reshape(n, -1) - load(name)).max())
        worst[name] = delta
        assert delta <= 1e-5, f"{file} {name}: max |Δ| = {delta}"
print(" ".join(f"{k} {v:.2e}" for k, v in worst.items()))

"""A policy's ONNX files run by onnxruntime against burn's outputs.

    python onnx_check.py POLICY_DIR DUMP_DIR

POLICY_DIR holds representation.onnx, dynamics.onnx and prediction.onnx; DUMP_DIR what
`sylva bench runtime --dump` writes: the network inputs of evaluation steps (observation.npy,
action.npy) and burn's outputs on them (latent.npy, next_latent.npy, reward_logits.npy,
policy_logits.npy, value_logits.npy, next_policy_logits.npy, next_value_logits.npy). Every
file passes onnx.checker.check_model (full check); h on the observations, g on burn's latents
and the actions, f on burn's latents and next latents each equal burn's outputs within 1e-5
(absolute). Prints the rows and the largest difference per output as JSON.
"""

import json
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort

policy, dump = Path(sys.argv[1]), Path(sys.argv[2])
load = lambda name: np.load(dump / f"{name}.npy", mmap_mode="r")
session = {}
for f in ["representation", "dynamics", "prediction"]:
    onnx.checker.check_model(onnx.load(policy / f"{f}.onnx"), full_check=True)
    session[f] = ort.InferenceSession(str(policy / f"{f}.onnx"), providers=["CPUExecutionProvider"])
obs, action = load("observation"), load("action")
n = obs.shape[0]
actions = session["dynamics"].get_inputs()[1].shape[1]
worst = {}


def check(name, got, rows):
    delta = float(np.abs(got - load(name)[rows]).max())
    worst[name] = max(worst.get(name, 0.0), delta)


# In blocks, so that a dump of thousands of observations is never in memory at once.
for lo in range(0, n, 100):
    rows = slice(lo, min(n, lo + 100))
    (latent,) = session["representation"].run(["latent"], {"observation": np.asarray(obs[rows])})
    check("latent", latent, rows)
    burn_latent = np.asarray(load("latent")[rows])
    onehot = np.eye(actions, dtype=np.float32)[np.asarray(action[rows])]
    nxt, reward = session["dynamics"].run(None, {"latent": burn_latent, "action": onehot})
    check("next_latent", nxt, rows)
    check("reward_logits", reward, rows)
    for prefix, lat in [("", burn_latent), ("next_", np.asarray(load("next_latent")[rows]))]:
        p, v = session["prediction"].run(None, {"latent": lat})
        check(prefix + "policy_logits", p, rows)
        check(prefix + "value_logits", v, rows)
print(json.dumps({"rows": n, "max_abs_diff": worst}))
bad = {k: v for k, v in worst.items() if not v <= 1e-5}
assert not bad, f"outputs beyond 1e-5: {bad}"

"""An exported policy on its three backends — burn (model.bpk), sylva's burn-free runtime and
onnxruntime (the ONNX files) — chooses the same action at every step of the same episodes;
a backend that cannot run is a one-line error. SYLVA_BACKEND_EPISODES sets the episodes per
policy (default 2; docs/onnx.md reports 20)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import sylva

POLICIES = Path(__file__).resolve().parents[2] / "policies"
EPISODES = int(os.environ.get("SYLVA_BACKEND_EPISODES", "2"))


@pytest.mark.parametrize("name", ["quality-2d", "coverage-2d", "quality-3d", "coverage-3d"])
def test_the_three_backends_choose_the_same_actions(name):
    path = str(POLICIES / name)
    burn = sylva.load_policy(path)
    others = {b: sylva.load_policy(path, backend=b) for b in ("native", "onnx")}
    env = sylva.make(burn.task) if EPISODES > 2 else sylva.make(burn.task, max_steps=40)
    steps = 0
    for seed in range(1001, 1001 + EPISODES):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            a = burn.act(obs, info)
            for b, p in others.items():
                assert p.act(obs, info) == a, f"{name} seed {seed} step {info['step']}: {b}"
            obs, _, te, tr, info = env.step(a)
            done = te or tr
            steps += 1
    assert steps >= 2 * min(EPISODES, 2)
    print(f"{name}: {steps} steps, the same action on all three backends")


def test_a_backend_that_cannot_run_is_refused(tmp_path):
    with pytest.raises(ValueError, match="backend 'jax'"):
        sylva.load_policy(str(POLICIES / "quality-2d"), backend="jax")
    with pytest.raises(ValueError, match="no `onnx` section"):
        sylva.load_policy(str(POLICIES / "quality-2d-long"), backend="onnx")
    # ONNX files that do not match policy.json.
    bad = tmp_path / "policy"
    shutil.copytree(POLICIES / "quality-2d", bad)
    shutil.copy(POLICIES / "quality-2d" / "prediction.onnx", bad / "dynamics.onnx")
    for backend in ("native", "onnx"):
        with pytest.raises(ValueError, match=r"dynamics.onnx: inputs \[latent\], policy.json says \[latent, action\]"):
            sylva.load_policy(str(bad), backend=backend)
    with pytest.raises(ValueError, match="recovery=True"):
        sylva.load_policy(str(POLICIES / "quality-2d"), env=sylva.make("quality-2d"), recovery=True, backend="onnx")


def test_plan_decides_as_the_evaluation_did(tmp_path):
    """sylva.plan on a state `sylva eval --record-states` wrote (the CLI records states)."""
    out = tmp_path / "ev"
    policy = f"muzero:{POLICIES / 'quality-2d'}"
    exe = Path(__file__).resolve().parents[2] / "target" / "release" / "sylva"
    if not exe.exists():
        pytest.skip("the sylva binary is not built")
    subprocess.run(
        [str(exe), "eval", "--task", "quality-2d", "--policies", policy, "--seeds", "1001", "--record", "1",
         "--record-states", "3", "--out", str(out)],
        check=True, capture_output=True,
    )
    state_dir = out / "record" / "muzero-quality-2d-1001-0-step3"
    state = json.loads((state_dir / "state.json").read_text())
    r = sylva.plan(str(state_dir), policy, tuple(state["pose"][:2]), steps=3)
    assert r["action"] == state["action"]
    assert len(r["path"]) == 4 and r["history"] == 2
    with pytest.raises(ValueError, match="outside the map"):
        sylva.plan(str(state_dir), policy, (1e4, 0.0))

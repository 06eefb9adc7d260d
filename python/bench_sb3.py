"""Env steps per second through SB3: sylva.sb3.SylvaVecEnv (every env stepped in native threads)
against SB3's DummyVecEnv over sylva.make envs (one after the other), same task, envs and
actions. Prints one JSON object. Needs stable-baselines3 (python/test-sb3.sh's venv):

    target/sb3-venv/bin/python python/bench_sb3.py --task coverage-2d --envs 8 --steps 300
"""

import argparse
import json
import time

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

import sylva
from sylva.sb3 import SylvaVecEnv


def run(env, steps: int, seed: int) -> float:
    env.seed(seed)
    env.reset()
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        masks = np.stack(env.env_method("action_masks"))
        env.step(np.array([rng.choice(np.flatnonzero(m)) for m in masks]))
    return env.num_envs * steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="coverage-2d")
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=300, help="vector steps per run")
    a = p.parse_args()
    ours = SylvaVecEnv(a.task, num_envs=a.envs, seed=1)
    dummy = DummyVecEnv([lambda: sylva.make(a.task) for _ in range(a.envs)])
    ours_sps, dummy_sps = run(ours, a.steps, 1), run(dummy, a.steps, 1)
    print(json.dumps({
        "task": a.task,
        "envs": a.envs,
        "steps": a.steps,
        "sylva_sb3_steps_per_s": round(ours_sps, 1),
        "dummy_vec_env_steps_per_s": round(dummy_sps, 1),
        "ratio": round(ours_sps / dummy_sps, 2),
    }))


if __name__ == "__main__":
    main()

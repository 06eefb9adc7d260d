"""Python `make_vec` steps per second against `sylva bench env` on the same task, env count and
step count, in the same run (the number of env steps over the wall-clock time of the stepping,
random allowed actions, after a warm-up).

    target/python-venv/bin/python python/bench.py [--task quality-2d] [--envs 64] [--steps 20000]

Prints one JSON object: both rates and their ratio.
"""

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

import sylva


def python_rate(task: str, envs: int, steps: int, seed: int) -> float:
    venv = sylva.make_vec(task, num_envs=envs, seed=seed, copy=False)
    _, infos = venv.reset()
    rng = np.random.default_rng(seed)

    def act(masks):
        # A random allowed action per env, without a Python loop over the envs.
        return np.argmax(masks * rng.random(masks.shape), axis=1)

    for _ in range(5):
        _, _, _, _, infos = venv.step(act(infos["action_mask"]))
    rounds = max(1, -(-steps // envs))
    t = time.perf_counter()
    for _ in range(rounds):
        _, _, _, _, infos = venv.step(act(infos["action_mask"]))
    return rounds * envs / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="quality-2d")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--sylva", default=str(Path(__file__).resolve().parent.parent / "target/release/sylva"))
    a = p.parse_args()
    cli = json.loads(
        subprocess.run(
            [a.sylva, "bench", "env", "--task", a.task, "--envs", str(a.envs), "--steps", str(a.steps),
             "--seed", str(a.seed), "--json"],
            check=True, capture_output=True, text=True,
        ).stdout
    )
    py = python_rate(a.task, a.envs, a.steps, a.seed)
    out = {"task": a.task, "envs": a.envs, "steps": a.steps, "rust_steps_per_s": cli["steps_per_s"],
           "python_steps_per_s": py, "ratio": py / cli["steps_per_s"]}
    print(json.dumps(out))


if __name__ == "__main__":
    main()

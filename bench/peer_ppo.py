"""The peer learner: sb3-contrib's MaskablePPO trained on sylva's vector env (``sylva.sb3``) for a
fixed wall-clock, its checkpoints chosen on validation seeds and evaluated beside sylva's
policies by sylva's own evaluator (``sylva.evaluate`` with ``sylva.external``), so its rows are
measured on the same episodes with the same code. Run it through bench/peer_ppo.sh (which
makes the venv); three subcommands:

    train   --task quality-2d-long-frontier --observation '{"dtype": "uint8", ...}' --seconds 2861 --out RUN
    select  --run RUN --task quality-2d-long --seeds 501,...,520 --out DIR [--measure qroi_auc]
    eval    --run RUN --model RUN/checkpoints/ppo-T.zip --task quality-2d-long --seeds ... --out DIR
"""

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
from sb3_contrib import MaskablePPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

import sylva
from sylva.sb3 import SylvaVecEnv

#: MaskablePPO's settings here: SB3's Atari-style PPO (NatureCNN over uint8 images) with
#: sylva's 16 envs; rewards normalized by a running return scale (sylva's rewards reach
#: several units per step, far from PPO's usual scale).
HYPER = dict(
    n_steps=128,
    batch_size=256,
    n_epochs=4,
    learning_rate=2.5e-4,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.1,
    ent_coef=0.01,
    vf_coef=0.5,
)


class Clock(BaseCallback):
    """Stops training after `seconds` of wall-clock, saving a checkpoint every `seconds /
    checkpoints` and logging progress (time, timesteps, mean return of the episodes ended)."""

    def __init__(self, seconds: float, checkpoints: int, out: Path):
        super().__init__()
        self.seconds, self.every, self.out = seconds, seconds / checkpoints, out
        self.t0 = time.perf_counter()
        self.next_save = self.every
        self.returns: list = []
        self.log = open(out / "progress.csv", "w", newline="")
        self.w = csv.writer(self.log)
        self.w.writerow(["time_s", "timesteps", "episodes", "return_mean", "discovered_mean"])
        self.discovered: list = []

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"]):
            if done:
                self.returns.append(float(info["episode_return"]))
                self.discovered.append(float(info["discovered"]))
        t = time.perf_counter() - self.t0
        if t >= self.next_save or t >= self.seconds:
            self.model.save(self.out / "checkpoints" / f"ppo-{self.num_timesteps}.zip")
            self.w.writerow([
                round(t, 1),
                self.num_timesteps,
                len(self.returns),
                round(float(np.mean(self.returns)), 3) if self.returns else "",
                round(float(np.mean(self.discovered)), 4) if self.discovered else "",
            ])
            self.log.flush()
            self.returns, self.discovered = [], []
            self.next_save += self.every
        return t < self.seconds


def train(a) -> None:
    out = Path(a.out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=False)
    torch.set_num_threads(a.threads)
    observation = json.loads(a.observation)
    env = SylvaVecEnv(a.task, num_envs=a.envs, seed=a.seed, observation=observation)
    venv = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=HYPER["gamma"])
    config = {
        "task": a.task,
        "observation": observation,
        "envs": a.envs,
        "seed": a.seed,
        "seconds": a.seconds,
        "checkpoints": a.checkpoints,
        "threads": a.threads,
        "policy": "CnnPolicy",
        "reward_normalization": "VecNormalize(norm_obs=False, norm_reward=True)",
        "hyper": HYPER,
        "versions": {
            "torch": torch.__version__,
            "sb3_contrib": __import__("sb3_contrib").__version__,
            "stable_baselines3": __import__("stable_baselines3").__version__,
        },
    }
    (out / "config.json").write_text(json.dumps(config, indent=1) + "\n")
    model = MaskablePPO("CnnPolicy", venv, seed=a.seed, device="cpu", verbose=0, **HYPER)
    clock = Clock(a.seconds, a.checkpoints, out)
    model.learn(total_timesteps=10**12, callback=clock)
    print(json.dumps({"run": str(out), "timesteps": model.num_timesteps, "seconds": round(time.perf_counter() - clock.t0, 1)}))


def external(run: Path, model_path: Path, name: str) -> "sylva.External":
    config = json.loads((run / "config.json").read_text())
    model = MaskablePPO.load(model_path, device="cpu")

    def act(obs, info):
        a, _ = model.predict(obs, action_masks=info["action_mask"], deterministic=True)
        return int(a)

    return sylva.external(name, act, observation=config["observation"])


def seeds(text: str) -> list:
    return sylva._sylva.parse_seeds(text)


def select(a) -> None:
    run = Path(a.run)
    torch.set_num_threads(a.threads)
    paths = sorted((run / "checkpoints").glob("ppo-*.zip"), key=lambda p: int(p.stem.split("-")[1]))
    agents = [external(run, p, f"maskable-ppo@{p.stem.split('-')[1]}") for p in paths]
    rows = sylva.evaluate(a.task, agents, seeds(a.seeds), out=a.out)
    best = max(rows, key=lambda r: r[a.measure])
    for r in rows:
        print(f"{r['policy']:>24} qroi_auc {r['qroi_auc']:.4f} coverage_auc {r['coverage_auc']:.4f} stalled {r['stalled_share']:.2f}")
    print(json.dumps({"selected": best["policy"], a.measure: best[a.measure]}))


def evaluate(a) -> None:
    run = Path(a.run)
    torch.set_num_threads(a.threads)
    policies = [p for p in a.policies.split(",") if p] + [external(run, Path(a.model), a.name)]
    rows = sylva.evaluate(a.task, policies, seeds(a.seeds), out=a.out)
    for r in rows:
        print(f"{r['policy']:>24} qroi_auc {r['qroi_auc']:.4f} [{r['qroi_auc_lo']:.4f}, {r['qroi_auc_hi']:.4f}] stalled {r['stalled_share']:.2f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="MaskablePPO for a fixed wall-clock, checkpoints in RUN/checkpoints")
    t.add_argument("--task", required=True)
    t.add_argument("--observation", default='{"dtype": "uint8"}', help="[observation] keys as JSON (uint8 for CnnPolicy)")
    t.add_argument("--seconds", type=float, required=True)
    t.add_argument("--checkpoints", type=int, default=10)
    t.add_argument("--envs", type=int, default=16)
    t.add_argument("--seed", type=int, default=1)
    t.add_argument("--threads", type=int, default=os.cpu_count())
    t.add_argument("--out", required=True)
    for name, help_ in (("select", "every checkpoint of RUN on the same episodes"), ("eval", "one checkpoint beside sylva's policies")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("--run", required=True)
        s.add_argument("--task", required=True)
        s.add_argument("--seeds", required=True)
        s.add_argument("--out", required=True)
        s.add_argument("--threads", type=int, default=1)
        if name == "select":
            s.add_argument("--measure", default="qroi_auc", help="the summary column that selects (highest mean)")
        if name == "eval":
            s.add_argument("--model", required=True)
            s.add_argument("--name", default="maskable-ppo")
            s.add_argument("--policies", default="", help="sylva policies beside it (the CLI's --policies)")
    a = p.parse_args()
    try:
        {"train": train, "select": select, "eval": evaluate}[a.cmd](a)
    except (ValueError, FileNotFoundError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()

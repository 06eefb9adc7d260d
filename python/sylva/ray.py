"""sylva on a Ray cluster: evaluation sweeps as Ray tasks, and training whose self-play runs in
Ray actors.

    python -m sylva.ray eval --address auto --task quality-3d --policies all --seeds 1,2,3,4,5 --out evals/q3
    python -m sylva.ray train --address auto --config quality-2d --actors 4 --out runs/q2-ray
    python -m sylva.ray bench --config smoke --actors 1,2

``eval`` plays every (policy, seed, episode) of ``sylva eval --task`` as a Ray task and writes
the same folder: ``summary.csv``, ``episodes.csv`` and ``steps.csv`` hold the CLI's numbers for
the same seeds (all but the wall-clock ``decision_ms``). ``train`` runs one learner in this
process and ``--actors`` self-play actors: each plays ``--steps-per-call`` steps of its envs
with the weights it was last sent (through Ray's object store), its finished games return to
the learner's replay buffer, and the learner keeps the config's ratio of env steps to gradient
steps; the run folder is ``sylva train``'s, with the final policy exported to ``OUT/policy``.

Every node needs this package installed, and the task files, training configs and policy
folders an argument names at the same path (presets are built in).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Optional

from . import _externals, _names, _seeds, _sylva

__all__ = ["evaluate", "train", "bench"]


def _ray():
    try:
        import ray
    except ImportError:
        raise ImportError("sylva.ray needs Ray: pip install 'ray>=2.40'") from None
    return ray


def _init(address: Optional[str], num_cpus: Optional[int] = None):
    ray = _ray()
    if not ray.is_initialized():
        kw = {"include_dashboard": False, "log_to_driver": False}
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=num_cpus, **kw)
    return ray


def _threads(n: int) -> dict:
    # Each Ray task or actor holds `n` CPUs: the envs' thread pool gets as many threads.
    return {"num_cpus": n, "runtime_env": {"env_vars": {"RAYON_NUM_THREADS": str(n)}}}


def _play_jobs(args, jobs):
    plan = _sylva.EvalPlan(*args)
    return [plan.play(j) for j in jobs]


def evaluate(
    task: str,
    policies,
    seeds,
    out,
    episodes_per_seed: int = 1,
    max_steps: Optional[int] = None,
    sims: Optional[int] = None,
    jobs_per_task: int = 1,
    cpus_per_task: int = 1,
    address: Optional[str] = None,
    reference: Optional[str] = None,
) -> list:
    """``sylva.evaluate`` with every job played as a Ray task (``jobs_per_task`` jobs each);
    writes the same folder ``out`` and returns its summary rows."""
    if jobs_per_task < 1 or cpus_per_task < 1:
        raise ValueError("jobs_per_task and cpus_per_task: allowed 1 or more")
    if _externals(policies):
        raise ValueError("sylva.ray.evaluate: `sylva.external` agents run in this process; evaluate them with sylva.evaluate")
    args = (str(task), _names(policies), _seeds(seeds), int(episodes_per_seed), max_steps, sims, reference)
    plan = _sylva.EvalPlan(*args)  # checks every argument here, before the cluster sees them
    plan.check_out(str(out))
    n = len(plan.jobs())
    ray = _init(address)
    play = ray.remote(**_threads(cpus_per_task))(_play_jobs)
    refs = [play.remote(args, list(range(i, min(i + jobs_per_task, n)))) for i in range(0, n, jobs_per_task)]
    episodes = [ep for chunk in ray.get(refs) for ep in chunk]
    return plan.write(episodes, str(out))


class _SelfPlay:
    """A Ray actor around one native self-play actor."""

    def __init__(self, config: str, index: int):
        self.actor = _sylva.Actor(config, index)
        self.version = -1

    def play(self, version: int, weights: bytes, learner_steps: int, steps: int):
        if version != self.version:
            self.actor.set_weights(weights, learner_steps)
            self.version = version
        return self.actor.play(steps)


def train(
    config: str,
    out,
    actors: int = 2,
    steps_per_call: int = 8,
    cpus_per_actor: int = 1,
    address: Optional[str] = None,
    progress=None,
) -> dict:
    """Train ``config`` (a training preset or file) with ``actors`` self-play actors on Ray and
    the learner here, into the run folder ``out``; exports ``out/policy`` at the end. Returns a
    summary (steps, env steps, seconds, env steps per second)."""
    if actors < 1 or steps_per_call < 1 or cpus_per_actor < 1:
        raise ValueError("actors, steps_per_call and cpus_per_actor: allowed 1 or more")
    learner = _sylva.Learner(str(config), str(out))
    ray = _init(address)
    remote = ray.remote(**_threads(cpus_per_actor))(_SelfPlay)
    pool = [remote.remote(str(config), i) for i in range(actors)]
    t0 = time.perf_counter()
    try:
        version, weights = 0, ray.put(learner.weights())
        pending = {a.play.remote(version, weights, learner.steps, steps_per_call): a for a in pool}
        while not learner.finished:
            [done], _ = ray.wait(list(pending), num_returns=1)
            actor = pending.pop(done)
            learner.add(ray.get(done))
            if learner.train() > 0:
                version, weights = version + 1, ray.put(learner.weights())
                if progress:
                    progress(learner.steps, learner.env_steps)
            pending[actor.play.remote(version, weights, learner.steps, steps_per_call)] = actor
    finally:
        # The actors hold their CPUs until killed.
        for a in pool:
            ray.kill(a)
    policy = learner.export(os.path.join(str(out), "policy"))
    secs = time.perf_counter() - t0
    return {
        "run": str(out),
        "policy": policy,
        "actors": actors,
        "learner_steps": learner.steps,
        "env_steps": learner.env_steps,
        "seconds": round(secs, 3),
        "env_steps_per_s": round(learner.env_steps / secs, 2),
    }


def bench(config: str = "smoke", actors=(1, 2), steps_per_call: int = 8, seconds: float = 20.0, address=None) -> list:
    """Self-play throughput on Ray: for each actor count, env steps per second of all actors
    together over ``seconds`` of play (fixed initial weights, no learner steps)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        weights = _sylva.Learner(str(config), f"{tmp}/run").weights()
    ray = _init(address)
    remote = ray.remote(**_threads(1))(_SelfPlay)
    rows = []
    for n in actors:
        pool = [remote.remote(str(config), i) for i in range(n)]
        try:
            w = ray.put(weights)
            ray.get([a.play.remote(0, w, 0, 1) for a in pool])  # warm: weights loaded, envs reset
            t0, steps = time.perf_counter(), 0
            pending = {a.play.remote(0, w, 0, steps_per_call): a for a in pool}
            while time.perf_counter() - t0 < seconds:
                [done], _ = ray.wait(list(pending), num_returns=1)
                a = pending.pop(done)
                steps += ray.get(done)["env_steps"]
                pending[a.play.remote(0, w, 0, steps_per_call)] = a
            secs = time.perf_counter() - t0
        finally:
            for a in pool:
                ray.kill(a)
        rows.append({"actors": n, "env_steps": steps, "seconds": round(secs, 3), "env_steps_per_s": round(steps / secs, 2)})
    return rows


def _seed_list(text: str) -> list:
    """The CLI's --seeds: comma-separated integers, checked by the CLI's own parser."""
    return _sylva.parse_seeds(text)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m sylva.ray", description=__doc__.split("\n\n")[0])
    p.add_argument("--address", help="a running Ray cluster (`auto`, or host:port); default: a local one")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("eval", help="sylva eval --task's evaluation, one Ray task per job")
    e.add_argument("--task", required=True)
    e.add_argument("--policies", default="all")
    e.add_argument("--seeds", default="1,2,3")
    e.add_argument("--episodes-per-seed", type=int, default=1)
    e.add_argument("--max-steps", type=int)
    e.add_argument("--sims", type=int)
    e.add_argument("--jobs-per-task", type=int, default=1)
    e.add_argument("--cpus-per-task", type=int, default=1)
    e.add_argument("--reference")
    e.add_argument("--out", required=True)
    t = sub.add_parser("train", help="training with self-play actors on Ray")
    t.add_argument("--config", required=True)
    t.add_argument("--actors", type=int, default=2)
    t.add_argument("--steps-per-call", type=int, default=8)
    t.add_argument("--cpus-per-actor", type=int, default=1)
    t.add_argument("--out", required=True)
    b = sub.add_parser("bench", help="self-play env steps per second with 1, 2, … actors (JSON)")
    b.add_argument("--config", default="smoke")
    b.add_argument("--actors", default="1,2")
    b.add_argument("--steps-per-call", type=int, default=8)
    b.add_argument("--seconds", type=float, default=20.0)
    for s in (e, t, b):
        s.add_argument("--address", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    try:
        if a.command == "eval":
            rows = evaluate(
                a.task, a.policies, _seed_list(a.seeds), a.out, a.episodes_per_seed, a.max_steps, a.sims,
                a.jobs_per_task, a.cpus_per_task, a.address, a.reference,
            )
            print(f"{a.out}: {len(rows)} policies")
            for r in rows:
                print(f"  {r['policy']}: qroi_auc {r['qroi_auc']:.4f}, q_auc {r['q_auc']:.4f}, coverage_auc {r['coverage_auc']:.4f}")
        elif a.command == "train":
            last = [0.0]

            def show(step, env_steps):
                if time.perf_counter() - last[0] >= 5.0:
                    last[0] = time.perf_counter()
                    print(f"learner step {step}, env steps {env_steps}", file=sys.stderr, flush=True)

            print(json.dumps(train(a.config, a.out, a.actors, a.steps_per_call, a.cpus_per_actor, a.address, show)))
        else:
            counts = [int(x) for x in a.actors.split(",")]
            print(json.dumps(bench(a.config, counts, a.steps_per_call, a.seconds, a.address), indent=1))
    except (ValueError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

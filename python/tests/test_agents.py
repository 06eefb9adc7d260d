"""Python agents: the baselines bound to an env and the exported policies play the episodes
the evaluator plays, one env or a vector of them; errors."""

import csv
from pathlib import Path

import numpy as np
import pytest

import sylva

POLICY = str(Path(__file__).resolve().parents[2] / "policies" / "coverage-2d")


def _episode(env, agent, seed):
    obs, info = env.reset(seed=seed)
    actions, ret, done = [], 0.0, False
    while not done:
        a = agent.act(obs, info)
        actions.append(int(a))
        obs, r, te, tr, info = env.step(a)
        ret += r
        done = te or tr
    return actions, ret


def _evaluated(tmp_path, policy, seed, max_steps):
    out = tmp_path / f"eval-{abs(hash(policy))}"
    sylva.evaluate("coverage-2d", [policy], [seed], out, max_steps=max_steps)
    with open(out / "steps.csv", newline="") as f:
        actions = [int(r["action"]) for r in csv.DictReader(f)][1:]
    with open(out / "episodes.csv", newline="") as f:
        ret = float(next(csv.DictReader(f))["return"])
    return actions, ret


@pytest.mark.parametrize("policy", ["closest-frontier", "random-frontier", "nbv-rmin", "rh-nbv", "nbt-nobs"])
def test_a_baseline_agent_plays_the_evaluators_episode(tmp_path, policy):
    env = sylva.make("coverage-2d", max_steps=30)
    actions, ret = _episode(env, sylva.agent(policy, env), seed=3)
    want_actions, want_ret = _evaluated(tmp_path, policy, 3, 30)
    assert actions == want_actions
    assert abs(ret - want_ret) < 1e-6


def test_an_exported_policy_plays_the_evaluators_episode_from_observations_alone(tmp_path):
    env = sylva.make("coverage-2d", max_steps=30)
    policy = sylva.load_policy(POLICY)
    assert policy.name == f"muzero:{POLICY}"
    actions, ret = _episode(env, policy, seed=4)
    want_actions, want_ret = _evaluated(tmp_path, f"muzero:{POLICY}", 4, 30)
    assert actions == want_actions
    assert abs(ret - want_ret) < 1e-6
    # Its next episode starts afresh: the same seed plays the same again.
    assert _episode(env, policy, seed=4) == (actions, ret)


@pytest.mark.parametrize("name", ["closest-frontier", f"muzero:{POLICY}"])
def test_a_vector_agent_plays_each_env_as_a_single_agent_does(name):
    n, seed, steps = 3, 11, 25
    venv = sylva.make_vec("coverage-2d", n, seed=seed, max_steps=steps)
    agent = sylva.agent(name, venv) if name == "closest-frontier" else sylva.load_policy(name[7:])
    obs, info = venv.reset()
    got = []
    for _ in range(steps):
        a = agent.act(obs, info)
        assert a.shape == (n,) and a.dtype == np.int64
        got.append(a.copy())
        obs, _, _, _, info = venv.step(a)
    got = np.array(got)
    for i in range(n):
        env = sylva.make("coverage-2d", max_steps=steps)
        single = sylva.agent(name, env)
        actions, _ = _episode(env, single, seed=sylva.derive_seed(seed, i, 0))
        assert list(got[:, i]) == actions, f"env {i}"


def test_agent_errors_are_value_and_type_errors():
    env = sylva.make("coverage-2d", max_steps=10)
    with pytest.raises(ValueError, match="plans on the robot's map"):
        sylva.agent("closest-frontier")
    with pytest.raises(ValueError, match="unknown policy `nope`: allowed all, random"):
        sylva.agent("nope", env)
    with pytest.raises(ValueError, match="one policy name"):
        sylva.agent("random,closest-frontier", env)
    with pytest.raises(ValueError, match="policy folder missing does not exist"):
        sylva.load_policy("missing")
    with pytest.raises(ValueError, match="recovery=True"):
        sylva.load_policy(POLICY, recovery=True)
    with pytest.raises(TypeError, match="allowed a sylva env"):
        sylva.agent("random", object())
    with pytest.raises(ValueError, match="reset it first"):
        sylva.agent("random", env).act(None, None)
    policy = sylva.load_policy(POLICY)
    with pytest.raises(ValueError, match="observations of shape"):
        policy.act(np.zeros((1, 2, 3), np.float32), {"step": 0, "action_mask": np.ones(9, bool)})
    with pytest.raises(ValueError, match="`sims` = 0 is out of range"):
        sylva.load_policy(POLICY, sims=0)

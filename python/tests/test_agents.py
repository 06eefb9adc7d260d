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


def _rule(obs, info):
    """A deterministic rule that reads the observation: the allowed move picked by its sum."""
    allowed = np.flatnonzero(info["action_mask"])
    return int(allowed[int(obs.astype(np.int64).sum()) % len(allowed)])


def test_an_external_agent_plays_the_evaluators_episodes_with_its_own_observation(tmp_path):
    seeds, steps, seen = [5, 6], 25, {}
    own = {"dtype": "uint8", "time_channel": True}

    def act(obs, info):
        seen.setdefault(int(info["world_seed"]), []).append((int(info["step"]), obs.copy()))
        return _rule(obs, info)

    mine = sylva.external("mine", act, observation=own)
    rows = sylva.evaluate("coverage-2d", ["random", mine], seeds, tmp_path / "ev", max_steps=steps)
    assert [r["policy"] for r in rows] == ["random", "mine"]
    with open(tmp_path / "ev" / "episodes.csv", newline="") as f:
        returns = {int(r["seed"]): float(r["return"]) for r in csv.DictReader(f) if r["policy"] == "mine"}
    assert len(seen) == 2 and sorted(returns) == seeds
    task_channels = sylva.make("coverage-2d").observation_space.shape[0]
    for s in seeds:
        # The same episode in a Python env of the agent's observation: the same observations
        # step by step, the same return as the evaluator's.
        env = sylva.make("coverage-2d", max_steps=steps, observation=own)
        obs, info = env.reset(seed=sylva.eval_episode_seed(s, 0))
        calls = seen[int(info["world_seed"])]
        assert obs.dtype == np.uint8 and obs.shape[0] == task_channels + 1
        ret, done, t = 0.0, False, 0
        while not done:
            assert calls[t][0] == info["step"] == t and (calls[t][1] == obs).all(), f"seed {s} step {t}"
            obs, r, te, tr, info = env.step(_rule(obs, info))
            ret, done, t = ret + r, te or tr, t + 1
        assert t == len(calls) == steps
        assert abs(ret - returns[s]) < 1e-5


def test_external_agent_errors_name_the_agent_and_write_nothing(tmp_path):
    def boom(obs, info):
        raise RuntimeError("boom")

    cases = [
        (boom, "agent `bad`: `act` raised RuntimeError: boom"),
        (lambda obs, info: 9, r"agent `bad`: `act` returned 9 \(allowed 0 ..= 8\)"),
        (lambda obs, info: "x", "agent `bad`: `act` raised TypeError: returned 'x', not an int"),
    ]
    for act, message in cases:
        with pytest.raises(ValueError, match=message):
            sylva.evaluate("coverage-2d", [sylva.external("bad", act)], [1], tmp_path / "out", max_steps=5)
        assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="a built-in policy's name"):
        sylva.evaluate("coverage-2d", [sylva.external("random", boom)], [1], max_steps=5)
    with pytest.raises(TypeError, match="must be callable"):
        sylva.external("x", 3)
    with pytest.raises(ValueError, match="unknown field `colour`"):
        sylva.evaluate("coverage-2d", [sylva.external("x", boom, observation={"colour": 1})], [1], max_steps=5)

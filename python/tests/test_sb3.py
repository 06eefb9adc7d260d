"""Stable-Baselines3 and sb3-contrib on sylva's envs: SB3's env checker on the uint8 task, the
``sylva.sb3`` adapter against the Gymnasium vector env step by step, and MaskablePPO training
through it. SB3 needs torch (~3 GB), so these run from ``python/test-sb3.sh``, not in the
workspace's test command (skipped where SB3 is not installed)."""

import warnings

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")
sb3_contrib = pytest.importorskip("sb3_contrib")

from stable_baselines3.common.env_checker import check_env  # noqa: E402

import sylva  # noqa: E402
from sylva.sb3 import SylvaVecEnv  # noqa: E402

UINT8 = {"observation": {"dtype": "uint8"}}


def test_sb3_check_env_passes_the_uint8_task_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(sylva.make("coverage-2d", max_steps=10, **UINT8))
        check_env(sylva.make("quality-3d", max_steps=3, **UINT8))


def test_sb3_check_env_warns_about_float32_images():
    with pytest.warns(UserWarning, match="image"):
        check_env(sylva.make("coverage-2d", max_steps=10))


def test_the_adapter_steps_as_the_same_step_vector_env():
    n, seed = 3, 11
    ours = SylvaVecEnv("coverage-2d", num_envs=n, seed=seed, max_steps=6, **UINT8)
    ref = sylva.make_vec("coverage-2d", num_envs=n, seed=seed, max_steps=6, autoreset_mode="same-step", **UINT8)
    obs, (ro, _) = ours.reset(), ref.reset()
    assert obs.dtype == np.uint8 and (obs == ro).all() and ours.observation_space == ref.single_observation_space
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(15):
        masks = np.stack(ours.env_method("action_masks"))
        assert (masks == ref.action_masks()).all()
        a = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        obs, rew, done, infos = ours.step(a)
        ro, rr, rt, rtr, ri = ref.step(a)
        assert (obs == ro).all() and np.allclose(rew, rr) and (done == (rt | rtr)).all()
        for i in range(n):
            if done[i]:
                ended += 1
                # The ended episode's last info, as DummyVecEnv gives it; the next one's first
                # in reset_infos.
                last = ri["final_info"][i]
                assert infos[i]["step"] == last["step"] >= 1
                assert infos[i]["episode_return"] == last["episode_return"] != 0
                assert ours.reset_infos[i]["step"] == ri["step"][i] == 0
                assert (infos[i]["terminal_observation"] == ri["final_obs"][i]).all()
                assert infos[i]["TimeLimit.truncated"] == bool(rtr[i] and not rt[i])
            else:
                assert infos[i]["step"] == ri["step"][i]
                assert "terminal_observation" not in infos[i]
    assert ended >= n  # every env ended at least once (max_steps = 6)
    # seed() seeds the next reset: the same episodes again.
    ours.seed(seed)
    assert (ours.reset() == ref.reset(seed=seed)[0]).all()


def test_maskable_ppo_trains_a_few_hundred_steps_through_the_adapter():
    from sb3_contrib import MaskablePPO

    env = SylvaVecEnv("coverage-2d", num_envs=4, seed=3, max_steps=40, **UINT8)
    model = MaskablePPO("CnnPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    obs = env.reset()
    for _ in range(20):
        masks = env.action_masks()
        actions, _ = model.predict(obs, action_masks=masks, deterministic=True)
        assert masks[np.arange(4), actions].all()  # only allowed moves
        obs, _, _, _ = env.step(actions)

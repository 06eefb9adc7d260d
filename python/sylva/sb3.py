"""sylva's vector env as a Stable-Baselines3 ``VecEnv``.

SB3 takes its own ``VecEnv`` type, not Gymnasium's vector envs. ``SylvaVecEnv`` wraps
``sylva.make_vec`` (every env stepped in parallel native threads, one observation array) in
SB3's interface, so that SB3 and sb3-contrib train on it directly:

    from sb3_contrib import MaskablePPO
    from sylva.sb3 import SylvaVecEnv

    env = SylvaVecEnv("coverage-2d", num_envs=8, seed=1, observation={"dtype": "uint8"})
    model = MaskablePPO("CnnPolicy", env, n_steps=64).learn(10_000)

SB3's conventions: an episode that ends resets its env at once (the step returns the next
episode's first observation; ``infos[i]`` is the ended episode's last info, with
``infos[i]["terminal_observation"]`` its last observation and ``infos[i]["TimeLimit.truncated"]``
saying it was cut at ``max_steps``; ``reset_infos[i]`` holds the next episode's first info); ``seed(s)`` seeds the
next reset (env ``i`` then plays the episodes ``sylva.derive_seed(s, i, k)``);
``env_method("action_masks")`` gives each env's allowed actions, as MaskablePPO asks for them.
``observation={"dtype": "uint8"}`` gives uint8 observations in [0, 255], which SB3's
``CnnPolicy`` expects (float32 observations in [0, 1] need ``normalize_images=False``).

This module imports ``stable_baselines3`` (``pip install stable-baselines3``); the rest of
sylva does not need it.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from . import SylvaVectorEnv

__all__ = ["SylvaVecEnv"]


class SylvaVecEnv(VecEnv):
    """``num_envs`` envs of ``task`` (a preset or a task TOML file) as an SB3 ``VecEnv``; task
    keys are overridden by keyword (``max_steps=100``, ``observation={"dtype": "uint8"}``)."""

    def __init__(self, task: str = "quality-2d", num_envs: int = 8, seed: Optional[int] = None, **overrides: Any):
        self.venv = SylvaVectorEnv(
            task, num_envs, autoreset_mode=AutoresetMode.SAME_STEP, seed=seed, copy=True, **overrides
        )
        self.render_mode = None
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: Optional[np.ndarray] = None

    def reset(self):
        if any(self._options):
            raise ValueError(f"reset options {self._options}: sylva's envs take none")
        # None: the vector env's own next seed (the constructor's `seed` at the first reset).
        obs, infos = self.venv.reset(seed=self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = self._split(infos)
        return obs

    def seed(self, seed: Optional[int] = None):
        """Seed the next ``reset``: env ``i`` plays the episodes ``derive_seed(seed, i, k)``
        (one seed for all envs, unlike SB3's ``seed + i`` per env)."""
        if seed is None:
            return [None] * self.num_envs
        if not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed {seed}: allowed 0 ..= 2**64 - 1")
        self._seeds = [int(seed)] + [None] * (self.num_envs - 1)
        return list(self._seeds)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(-1)

    def step_wait(self):
        if self._actions is None:
            raise ValueError("step_wait: call step_async (or step) first")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        out = self._split(infos)
        ended = terminated | truncated
        for i in np.flatnonzero(ended):
            # SB3's convention (DummyVecEnv's): the step's info is the ended episode's last; the
            # next episode's first goes to reset_infos.
            self.reset_infos[i] = out[i]
            out[i] = dict(infos["final_info"][i])
            out[i]["terminal_observation"] = infos["final_obs"][i]
            out[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), ended, out

    def _split(self, infos: dict) -> list[dict]:
        """Gymnasium's dict of per-env arrays as SB3's list of per-env dicts."""
        keys = [k for k in infos if not k.startswith("_") and k not in ("final_obs", "final_info")]
        return [{k: infos[k][i] for k in keys} for i in range(self.num_envs)]

    def action_masks(self) -> np.ndarray:
        """Every env's allowed actions, (num_envs, 9) bools."""
        return self.venv.action_masks()

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"set_attr({attr_name!r}): sylva's envs are configured by task keys at construction")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name == "action_masks" and not method_args and not method_kwargs:
            masks = self.venv.action_masks()
            return [masks[i] for i in self._get_indices(indices)]
        raise AttributeError(f"env_method({method_name!r}): allowed 'action_masks'")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        raise NotImplementedError("render the envs with sylva.make_vec(..., render_mode='rgb_array')")

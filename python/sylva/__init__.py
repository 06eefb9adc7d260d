"""sylva's exploration environments for Gymnasium.

A robot with a lidar explores a procedural natural world; the reward is the predicted quality of
the 3D map it builds (the thesis's viewpoint statistics through a quality predictor), or the
ground it discovers. The envs are sylva's Rust envs, the same as the CLI's (`sylva eval --task`,
`sylva train`).

    import gymnasium as gym
    import sylva

    env = gym.make("sylva/quality-2d-v0")           # or sylva.make("quality-2d", max_steps=100)
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(info["action_mask"].argmax())

    envs = sylva.make_vec("quality-2d", num_envs=16, seed=1)   # N envs in parallel threads

    agent = sylva.agent("closest-frontier", env)      # a baseline, reading env's map
    policy = sylva.load_policy("policies/quality-2d")  # an exported policy (observations only)
    action = policy.act(obs, info)

    rows = sylva.evaluate("quality-2d", ["closest-frontier", policy], seeds=[1, 2, 3])

    mine = sylva.external("mine", lambda obs, info: int(info["action_mask"].argmax()))
    rows = sylva.evaluate("quality-2d", ["closest-frontier", mine], seeds=[1, 2, 3])

    table = sylva.assess("scans/", "poses.tum", preset="real")  # a real map, per cuboid

Spreading evaluations and self-play over a Ray cluster: ``sylva.ray`` (``python -m sylva.ray``).
"""

from __future__ import annotations

import json
from typing import Any, Optional

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _sylva
from ._sylva import assess, derive_seed, eval_episode_seed, plan, task_presets

__all__ = [
    "SylvaEnv",
    "SylvaVectorEnv",
    "Agent",
    "make",
    "make_vec",
    "agent",
    "load_policy",
    "evaluate",
    "assess",
    "plan",
    "External",
    "external",
    "eval_episode_seed",
    "derive_seed",
    "task_presets",
    "TASKS",
]

#: The task presets registered with Gymnasium as ``sylva/<task>-v0``.
TASKS = ("coverage-2d", "quality-2d", "coverage-3d", "quality-3d", "quality-2d-long", "quality-3d-long")


def _overrides(overrides: dict) -> Optional[str]:
    if not overrides:
        return None
    try:
        return json.dumps(overrides)
    except TypeError as e:
        raise TypeError(f"task overrides: {e}") from None


_MODES = {AutoresetMode.NEXT_STEP: "next-step", AutoresetMode.SAME_STEP: "same-step"}


def _mode(m) -> AutoresetMode:
    """An ``AutoresetMode``, or its name or value as a string (``"next-step"`` too)."""
    if isinstance(m, AutoresetMode) and m in _MODES:
        return m
    if isinstance(m, str):
        for mode, name in _MODES.items():
            if m in (name, mode.value, mode.name):
                return mode
    raise ValueError(f"autoreset_mode {m!r}: allowed AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP")


def _obs_space(core) -> spaces.Box:
    """The observation space of a native env: float32 in [0, 1], or uint8 in [0, 255] where the
    task says ``[observation] dtype = "uint8"``."""
    if core.obs_dtype == "uint8":
        return spaces.Box(0, 255, core.obs_shape, np.uint8)
    return spaces.Box(0.0, 1.0, core.obs_shape, np.float32)


def _quantize(obs: np.ndarray, out: Optional[np.ndarray] = None) -> np.ndarray:
    """float32 observations in [0, 1] as uint8 in [0, 255]: the value × 255, rounded."""
    if out is None:
        out = np.empty(obs.shape, np.uint8)
    np.rint(obs * np.float32(255.0), out=out, casting="unsafe")
    return out


class SylvaEnv(gymnasium.Env):
    """One exploration env: a task preset (``quality-2d``, ``quality-3d``, ``coverage-2d``,
    ``coverage-3d``, ...) or a task TOML file, with task keys overridden by keyword
    (``max_steps=100``, ``reward={"scale": 0.02}``).

    Observations are float32 (C, H, W) in [0, 1], or uint8 in [0, 255] with
    ``observation={"dtype": "uint8"}`` (the task key ``[observation] dtype``); the 9 actions are
    stay and the 8 moves; ``info["action_mask"]`` says which are allowed. ``render()`` returns an
    RGB array.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(self, task: str = "quality-2d", render_mode: Optional[str] = None, **overrides: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: allowed None, 'rgb_array'")
        self._core = _sylva.Env(str(task), _overrides(overrides))
        self.task = str(task)
        self.render_mode = render_mode
        self.observation_space = _obs_space(self._core)
        self._uint8 = self._core.obs_dtype == "uint8"
        self.action_space = spaces.Discrete(self._core.n_actions)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options {sorted(options)}: sylva's envs take none")
        if seed is not None and not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed {seed}: allowed 0 ..= 2**64 - 1")
        # Without a seed, the episode's seed comes from the env's generator (Gymnasium's
        # np_random, seeded by the last reset that had one), so that reset(seed=s), reset()
        # is the same pair of episodes every time.
        episode = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63))
        obs, info = self._core.reset(episode)
        self._mask = info["action_mask"]
        return (_quantize(obs) if self._uint8 else obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self._core.step(int(action))
        self._mask = info["action_mask"]
        return (_quantize(obs) if self._uint8 else obs), reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """The allowed actions of the next step (9 bools), as sb3-contrib's MaskablePPO asks
        for them: ``info["action_mask"]`` of the last reset or step."""
        mask = getattr(self, "_mask", None)
        if mask is None:
            raise ValueError("action_masks: the env has no episode yet: reset it first")
        return mask

    def render(self):
        return self._core.render() if self.render_mode == "rgb_array" else None


class SylvaVectorEnv(VectorEnv):
    """``num_envs`` envs of one task stepped in parallel (native threads, the GIL released).

    Env ``i`` plays the episodes ``derive_seed(seed, i, k)``, k = 0, 1, … (``reset(seed=…)``
    restarts them). ``autoreset_mode`` is Gymnasium's ``NEXT_STEP`` (the step after an episode
    ends resets that env; its action is ignored) or ``SAME_STEP`` (the ending step resets at
    once; ``info["final_obs"]`` and ``info["final_info"]`` hold the ended episode's last
    observation and info). With ``copy=False`` every step returns the same observation array,
    overwritten in place (no allocation); with ``copy=True`` (the default) a copy. Observations
    are float32 in [0, 1], or uint8 in [0, 255] with ``observation={"dtype": "uint8"}``.
    """

    def __init__(
        self,
        task: str = "quality-2d",
        num_envs: int = 8,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        seed: Optional[int] = None,
        copy: bool = True,
        render_mode: Optional[str] = None,
        **overrides: Any,
    ):
        mode = _mode(autoreset_mode)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: allowed None, 'rgb_array'")
        self._core = _sylva.VecEnv(str(task), int(num_envs), _MODES[mode], _overrides(overrides))
        self.task = str(task)
        self.num_envs = int(num_envs)
        self.copy = copy
        self.render_mode = render_mode
        self._seed = seed
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"], "render_fps": 8}
        self.single_observation_space = _obs_space(self._core)
        # uint8 observations are written into one array, as the native env writes its float32s.
        self._u8 = np.empty((self.num_envs, *self._core.obs_shape), np.uint8) if self._core.obs_dtype == "uint8" else None
        self.single_action_space = spaces.Discrete(9)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        if options:
            raise ValueError(f"reset options {sorted(options)}: sylva's envs take none")
        if seed is None:
            seed = self._seed if self._seed is not None else int(np.random.SeedSequence().entropy % 2**63)
        if isinstance(seed, (list, tuple)):
            raise ValueError("seed: one int (env i then plays episodes derive_seed(seed, i, k))")
        if not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed {seed}: allowed 0 ..= 2**64 - 1")
        self._seed = None
        obs, infos = self._core.reset(int(seed))
        self._masks = infos["action_mask"]
        return self._out(obs), infos

    def _out(self, obs: np.ndarray) -> np.ndarray:
        if self._u8 is not None:
            obs = _quantize(obs, self._u8)
        return obs.copy() if self.copy else obs

    def step(self, actions):
        a = np.asarray(actions, dtype=np.int64).reshape(-1)
        if a.shape != (self.num_envs,):
            raise ValueError(f"{a.size} actions for {self.num_envs} envs")
        obs, rewards, terminated, truncated, infos, final_obs, final_info = self._core.step(np.ascontiguousarray(a))
        self._masks = infos["action_mask"]
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and any(o is not None for o in final_obs):
            ended = np.array([o is not None for o in final_obs])
            # Element by element: a list of equal-shaped arrays would broadcast into the array.
            fo = np.empty(self.num_envs, dtype=object)
            fi = np.empty(self.num_envs, dtype=object)
            for i, (o, inf) in enumerate(zip(final_obs, final_info)):
                fo[i] = o if o is None or self._u8 is None else _quantize(o)
                fi[i] = inf
            infos["final_obs"], infos["_final_obs"] = fo, ended
            infos["final_info"], infos["_final_info"] = fi, ended
        return self._out(obs), rewards, terminated, truncated, infos

    def action_masks(self) -> np.ndarray:
        """The allowed actions of every env's next step, (num_envs, 9) bools (sb3-contrib's
        ``action_masks()``): ``info["action_mask"]`` of the last reset or step."""
        masks = getattr(self, "_masks", None)
        if masks is None:
            raise ValueError("action_masks: the envs have no episode yet: reset them first")
        return masks

    def render(self):
        return tuple(self._core.render()) if self.render_mode == "rgb_array" else None


def make(task: str = "quality-2d", render_mode: Optional[str] = None, **overrides: Any) -> SylvaEnv:
    """One env of ``task`` (a preset name or a task TOML file), task keys overridden by
    keyword."""
    return SylvaEnv(task, render_mode=render_mode, **overrides)


def make_vec(task: str = "quality-2d", num_envs: int = 8, **kwargs: Any) -> SylvaVectorEnv:
    """``num_envs`` envs of ``task`` stepped in parallel; the keywords are ``SylvaVectorEnv``'s
    (``autoreset_mode``, ``seed``, ``copy``, ``render_mode``) and task keys."""
    return SylvaVectorEnv(task, num_envs, **kwargs)


def _core_of(env):
    """The native env of a sylva env, a sylva vector env, or a Gymnasium wrapper of one."""
    core = getattr(getattr(env, "unwrapped", env), "_core", None)
    if not isinstance(core, (_sylva.Env, _sylva.VecEnv)):
        raise TypeError(f"env {type(env).__name__}: allowed a sylva env (sylva.make, sylva.make_vec, gymnasium.make('sylva/...'))")
    return core


class Agent:
    """A policy choosing actions: ``act(obs, info) -> action`` (an int for one env, an int64
    array for a vector env). Made by ``sylva.agent`` and ``sylva.load_policy``.

    An agent bound to an env (``env=``) reads that env's robot map (the baselines must: they
    plan on it) and acts on the env's current state, so pass it the ``obs`` and ``info`` the
    env last returned. An exported policy without an env acts from ``obs`` and
    ``info["step"]`` / ``info["action_mask"]`` alone. Call ``act`` once per step; a step 0
    starts the agent's episode.
    """

    def __init__(self, name: str, env=None, sims: Optional[int] = None, seed: Optional[int] = None, backend: str = "burn"):
        name = str(name)
        if seed is not None and not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed {seed}: allowed 0 ..= 2**64 - 1")
        seed = None if seed is None else int(seed)
        self.name = name
        self._core = None if env is None else _core_of(env)
        self._agent = self._policy = None
        if self._core is not None and (backend == "burn" or not name.startswith("muzero:")):
            self._agent = _sylva.Agent(name, sims, seed)
        elif name.startswith("muzero:"):
            # Another backend acts from the env's observations and masks, as without an env.
            self._core = None
            self._policy = _sylva.Policy(name[len("muzero:") :], sims, backend)
            #: The task an exported policy was trained on: its observations are that task's.
            self.task = self._policy.task
        else:
            _sylva.Agent(name, sims, seed)  # the CLI's message for an unknown name
            raise ValueError(
                f"agent `{name}` plans on the robot's map: give it the env it plays, sylva.agent({name!r}, env)"
            )

    def __repr__(self) -> str:
        return f"sylva.Agent({self.name!r})"

    def act(self, obs, info):
        """The action of the next step (one env) or of every env (a vector env)."""
        if self._agent is not None:
            if isinstance(self._core, _sylva.VecEnv):
                return np.asarray(self._agent.act_vec(self._core), dtype=np.int64)
            return self._agent.act_env(self._core)
        obs = np.asarray(obs)
        # uint8 observations ([observation] dtype = "uint8") are the float32 ones × 255.
        obs = obs.astype(np.float32) / np.float32(255.0) if obs.dtype == np.uint8 else obs.astype(np.float32, copy=False)
        mask = np.asarray(info["action_mask"], dtype=bool)
        if obs.ndim == 3:
            a = self._policy.act(np.ascontiguousarray(obs[None]), [int(info["step"])], np.ascontiguousarray(mask[None]))
            return a[0]
        steps = [int(s) for s in np.asarray(info["step"]).reshape(-1)]
        return np.asarray(self._policy.act(np.ascontiguousarray(obs), steps, np.ascontiguousarray(mask)), dtype=np.int64)


def agent(name: str, env=None, sims: Optional[int] = None, seed: Optional[int] = None) -> Agent:
    """A policy of ``sylva eval --task`` as an agent: a baseline (``closest-frontier``,
    ``nbv-rmin``, ``random``, … — bound to the ``env`` whose map it reads; a vector env gets
    one agent per env, chosen in parallel) or ``muzero:PATH`` / ``muzero+recovery:PATH``.
    ``sims`` overrides an exported policy's search budget. Random choices are seeded from each
    episode's seed as ``sylva eval --task`` seeds them (so an episode plays as it does there),
    or from ``seed`` and the episode's seed when ``seed`` is given."""
    return Agent(name, env, sims, seed)


def load_policy(path, env=None, sims: Optional[int] = None, recovery: bool = False, backend: str = "burn") -> Agent:
    """An exported policy (``sylva export``'s folder, e.g. ``policies/quality-3d``) as an
    agent. Without ``env`` it acts from the observations and action masks alone; with
    ``recovery=True`` (which needs ``env``) the planner takes over while the robot stalls, as
    ``muzero+recovery:PATH``.

    ``backend`` picks the networks the search runs on: ``"burn"`` (``model.bpk``, as training
    runs them), ``"native"`` (sylva's burn-free runtime on the folder's ONNX files) or
    ``"onnx"`` (the ONNX files on onnxruntime, which must be installed). The search is sylva's
    in each; ``"native"`` and ``"onnx"`` check the files against ``policy.json`` first."""
    if backend not in ("burn", "native", "onnx"):
        raise ValueError(f"load_policy: backend {backend!r} (allowed: 'burn', 'native', 'onnx')")
    if recovery and env is None:
        raise ValueError("load_policy(recovery=True) plans on the robot's map: give it the env it plays")
    if recovery and backend != "burn":
        raise ValueError("load_policy(recovery=True) runs on the burn backend (backend='burn')")
    return Agent(f"muzero{'+recovery' if recovery else ''}:{path}", env, sims, backend=backend)


class External:
    """A policy of yours as ``sylva.evaluate`` plays it: ``act(obs, info) -> int`` chooses each
    step's action from the observation and the env's info dict (``info["action_mask"]``,
    ``info["step"]``, …), and the evaluator measures it as it measures the built-in policies,
    on the same episodes. Make one with ``sylva.external``."""

    def __init__(self, name: str, act, observation: Optional[dict] = None):
        if not callable(act):
            raise TypeError(f"sylva.external({name!r}): `act` must be callable, not {type(act).__name__}")
        if observation is not None and not isinstance(observation, dict):
            raise TypeError(f"sylva.external({name!r}): `observation` must be a dict of [observation] keys")
        self.name, self.act, self.observation = str(name), act, observation

    def __repr__(self) -> str:
        return f"sylva.External({self.name!r})"


def external(name: str, act, observation: Optional[dict] = None) -> External:
    """Your policy as an evaluated agent named ``name`` (the ``policy`` column; not a built-in
    policy's name): ``act(obs, info)`` returns each step's action (0 ..= 8). ``obs`` is the
    evaluated task's (C, H, W) observation with the ``[observation]`` keys of ``observation``
    changed — the observation the policy was trained with, e.g. ``{"dtype": "uint8"}`` for
    SB3's ``CnnPolicy``; the episodes, rewards and measures stay the task's. Episodes play in
    parallel threads and ``act`` is called for them in turn (holding the GIL), so it must not
    keep state between calls; an exception it raises, or an action that is not an int in
    0 ..= 8, ends the evaluation with a ``ValueError`` naming the agent."""
    return External(name, act, observation)


def _listed(policies) -> list:
    return [policies] if isinstance(policies, (str, Agent, External)) else list(policies)


def _names(policies) -> str:
    named = [p for p in _listed(policies) if not isinstance(p, External)]
    return ",".join(p.name if isinstance(p, Agent) else str(p) for p in named)


def _externals(policies) -> list:
    return [
        (p.name, p.act, None if p.observation is None else _overrides(p.observation))
        for p in _listed(policies)
        if isinstance(p, External)
    ]


def _seeds(seeds) -> list:
    seeds = [int(s) for s in ([seeds] if isinstance(seeds, int) else seeds)]
    if any(not 0 <= s < 2**64 for s in seeds):
        raise ValueError(f"seeds {seeds}: allowed 0 ..= 2**64 - 1")
    return seeds


class Evaluation(list):
    """An evaluation's summary: one dict per policy, keyed by ``summary.csv``'s columns and
    typed as the evaluation holds them (``int``, ``float``, ``str``, ``None`` for an empty
    cell); ``comparisons`` holds the rows of ``comparisons.csv`` (every policy against the best
    baseline of each measure, and against ``reference``: the paired difference, its 95 %
    interval, P(X > Y) and the verdict)."""

    def __init__(self, summary, comparisons):
        super().__init__(summary)
        self.comparisons = comparisons


def evaluate(
    task: str,
    policies,
    seeds,
    out=None,
    episodes_per_seed: int = 1,
    max_steps: Optional[int] = None,
    sims: Optional[int] = None,
    reference: Optional[str] = None,
) -> Evaluation:
    """``sylva eval task``'s evaluation: ``policies`` (names as the CLI takes them:
    ``closest-frontier``, ``nbv-rmin``, ``random``, ``muzero:policies/quality-2d``,
    ``muzero+recovery:PATH``, ``all``, … — or ``Agent``s, which stand for their policy, and
    ``External``s, your own policies (``sylva.external``); a list or a comma-separated string)
    on the same episodes of ``task``. With ``out`` the CLI's
    output folder is written there. Returns the summary (one dict per policy: ``qroi_auc``,
    ``qroi_auc_lo``, ``qroi_auc_hi``, ``diff_qroi_auc``, ``q_auc``, ``coverage_auc``,
    ``stalled_share``, ``decision_ms``, ``steps_to_70``, …), the numbers the CLI writes, with
    the comparisons as ``.comparisons``."""
    names, seeds = _names(policies), _seeds(seeds)
    summary, comparisons = _sylva.evaluate(
        str(task),
        names,
        seeds,
        None if out is None else str(out),
        int(episodes_per_seed),
        max_steps,
        sims,
        reference,
        _externals(policies),
    )
    return Evaluation(summary, comparisons)


def _vector_entry(num_envs: int = 8, task: str = "quality-2d", vectorization_mode=None, **kwargs):
    return SylvaVectorEnv(task, num_envs, **kwargs)


for _task in TASKS:
    gymnasium.register(
        id=f"sylva/{_task}-v0",
        entry_point="sylva:SylvaEnv",
        vector_entry_point="sylva:_vector_entry",
        kwargs={"task": _task},
    )

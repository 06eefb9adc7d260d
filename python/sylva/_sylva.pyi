"""Type stubs of sylva's native module (the envs; the Gymnasium classes wrap them)."""

from typing import Optional

import numpy as np
import numpy.typing as npt

class Env:
    """One exploration env of a task preset or file; `overrides` is a JSON object of task keys."""

    def __init__(self, task: str, overrides: Optional[str] = None) -> None: ...
    @property
    def obs_shape(self) -> tuple[int, int, int]: ...
    @property
    def n_actions(self) -> int: ...
    def reset(self, seed: Optional[int] = None) -> tuple[npt.NDArray[np.float32], dict]: ...
    def step(self, action: int) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict]: ...
    def render(self) -> npt.NDArray[np.uint8]: ...

class VecEnv:
    """N envs stepped in parallel with the GIL released; one (N, C, H, W) observation array."""

    def __init__(
        self, task: str, num_envs: int, autoreset_mode: str = "next-step", overrides: Optional[str] = None
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_shape(self) -> tuple[int, int, int]: ...
    def reset(self, seed: int) -> tuple[npt.NDArray[np.float32], dict]: ...
    def step(
        self, actions: npt.NDArray[np.int64]
    ) -> tuple[
        npt.NDArray[np.float32],
        npt.NDArray[np.float64],
        npt.NDArray[np.bool_],
        npt.NDArray[np.bool_],
        dict,
        list[Optional[npt.NDArray[np.float32]]],
        list[Optional[dict]],
    ]: ...
    def render(self) -> list[npt.NDArray[np.uint8]]: ...

def derive_seed(seed: int, index: int, episode: int) -> int:
    """The seed of episode `episode` of env `index` of a VecEnv reset with `seed`."""

def task_presets() -> list[str]:
    """The task presets."""

def evaluate(
    task: str,
    policies: str,
    seeds: list[int],
    out: str,
    episodes_per_seed: int = 1,
    max_steps: Optional[int] = None,
    sims: Optional[int] = None,
) -> str:
    """`sylva eval --task` into `out`; returns the folder's path."""

"""Type stubs of sylva's native module (the envs; the Gymnasium classes wrap them)."""

from typing import Any, Callable, Optional, Sequence, TypedDict

import numpy as np
import numpy.typing as npt

class Env:
    """One exploration env of a task preset or file; `overrides` is a JSON object of task keys."""

    def __init__(self, task: str, overrides: Optional[str] = None) -> None: ...
    @property
    def obs_shape(self) -> tuple[int, int, int]: ...
    @property
    def obs_dtype(self) -> str: ...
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
    @property
    def obs_dtype(self) -> str: ...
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

def eval_episode_seed(seed: int, episode: int) -> int:
    """The env seed of episode `episode` of seed `seed` in `sylva eval task`."""

def task_presets() -> list[str]:
    """The task presets."""

def evaluate(
    task: str,
    policies: str,
    seeds: list[int],
    out: Optional[str] = None,
    episodes_per_seed: int = 1,
    max_steps: Optional[int] = None,
    sims: Optional[int] = None,
    reference: Optional[str] = None,
    externals: list[tuple[str, Callable[[Any, dict], int], Optional[str]]] = ...,
) -> tuple[list[dict], list[dict]]:
    """`sylva eval task`'s evaluation (its folder written to `out` when given), with the Python
    agents `externals` (name, act, JSON of their `[observation]` keys) beside `policies`;
    returns its summary rows and comparison rows, typed by the files' columns."""

def assess(
    scans: Optional[str] = None,
    poses: Optional[str] = None,
    *,
    bag: Optional[str] = None,
    cloud_topic: Optional[str] = None,
    pose_topic: Optional[str] = None,
    tf: Optional[str] = None,
    pose_format: Optional[str] = None,
    preset: Optional[str] = None,
    extrinsic: Optional[Sequence[float]] = None,
    z_range: Optional[tuple[float, float]] = None,
    max_pose_gap: Optional[float] = None,
    max_range: Optional[float] = None,
    skip_turning: Optional[float] = None,
    roi: Optional[tuple[float, float, float, float]] = None,
    res: Optional[float] = None,
    cuboid: Optional[int] = None,
    grid: Optional[str] = None,
    config: Optional[str] = None,
    lidar: Optional[str] = None,
    reference: Optional[str] = None,
    reference_transform: Optional[Sequence[float]] = None,
) -> dict[str, np.ndarray]:
    """`sylva assess`'s per-cuboid table (quality.csv's columns) for scan files and poses or a
    bag, as float64 arrays (NaN where the file's cell is empty); keywords are the CLI's flags."""

def plan(
    map: str,
    policy: str,
    pose: tuple[float, float],
    steps: int = 1,
    step: Optional[int] = None,
    task: Optional[str] = None,
    sims: Optional[int] = None,
) -> dict[str, Any]:
    """`sylva plan`: one decision of `policy` (`muzero:DIR`, `muzero+recovery:DIR` or a goal
    policy) on the map folder `map` for a robot at `pose` (x, y; metres): the command's JSON
    fields (`action`, `next_cell`, `goal_cell`, `path`, `heat_at_goal`, `decision_ms`, …)."""

def parse_seeds(text: str) -> list[int]:
    """`--seeds` as the CLI parses it: comma-separated integers, with the CLI's messages."""

class Agent:
    """A `sylva eval --task` policy choosing the actions of the env (or each env of the VecEnv)
    it is given, reading its robot map; a new agent per episode, seeded as the evaluator seeds
    it (or from `seed` and the episode's seed)."""

    def __init__(self, name: str, sims: Optional[int] = None, seed: Optional[int] = None) -> None: ...
    @property
    def name(self) -> str: ...
    def act_env(self, env: Env) -> int: ...
    def act_vec(self, venv: VecEnv) -> list[int]: ...

class Policy:
    """An exported MuZero policy playing N envs from their observations and action masks."""

    def __init__(self, path: str, sims: Optional[int] = None, backend: str = "burn") -> None: ...
    @property
    def obs_shape(self) -> tuple[int, int, int]: ...
    @property
    def task(self) -> str: ...
    @property
    def spec_json(self) -> str: ...
    def act(
        self, obs: npt.NDArray[np.float32], steps: list[int], masks: npt.NDArray[np.bool_]
    ) -> list[int]: ...

class StepRec(TypedDict):
    step: int
    action: int
    reward: float
    discovered: float
    q: float
    qroi: float
    qocc: float
    qempty: float
    heatmap_total: float
    collision: bool

class Trace(TypedDict):
    recs: list[StepRec]
    world: str
    terminated: bool
    decision_ms: float

class EndedGame(TypedDict):
    ret: float
    coverage: float
    q: float

class PlayedGames(TypedDict):
    games: bytes
    ended: list[EndedGame]
    env_steps: int
    sims: int
    search_secs: float

class EvalPlan:
    """`sylva eval --task`'s jobs (policy, seed, episode), played in any process, and the
    output folder written from their episodes."""

    def __init__(
        self,
        task: str,
        policies: str,
        seeds: list[int],
        episodes_per_seed: int = 1,
        max_steps: Optional[int] = None,
        sims: Optional[int] = None,
        reference: Optional[str] = None,
    ) -> None: ...
    def jobs(self) -> list[tuple[str, int, int]]: ...
    def play(self, j: int) -> Trace: ...
    def check_out(self, out: str) -> None: ...
    def write(self, episodes: list[Trace], out: str) -> list[dict]: ...

class Actor:
    """A self-play actor of a training config (preset or file), actor `index` of the run."""

    def __init__(self, config: str, index: int) -> None: ...
    def set_weights(self, weights: bytes, learner_steps: int) -> None: ...
    def play(self, steps: int) -> PlayedGames: ...

class Learner:
    """The learner of a run whose self-play happens in `Actor`s, writing the run folder `out`."""

    def __init__(self, config: str, out: str) -> None: ...
    def weights(self) -> bytes: ...
    @property
    def steps(self) -> int: ...
    @property
    def env_steps(self) -> int: ...
    @property
    def finished(self) -> bool: ...
    def add(self, played: PlayedGames) -> None: ...
    def train(self) -> int: ...
    def export(self, out: str) -> str: ...

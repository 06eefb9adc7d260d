//! The reinforcement-learning environment (SPEC §10, thesis §6.4.3), shaped like Gymnasium ≥ 1.0:
//! an [`Env`] trait (`reset`, `step`, spaces, `render`), the exploration env [`ExploreEnv`] in 2D
//! and 3D with the `coverage` and `quality` tasks, a vectorised [`VecEnv`] stepped with rayon,
//! and step policies that run the goal policies of SPEC §9 (and `random`) in the same env.

mod agent;
mod env;
mod oracle;
mod recovery;
mod render;
mod saved;
mod spaces;
mod step_policy;
mod vec_env;

pub use agent::{Agent, AnyAgent, RobotMap, Turn};
pub use env::{AnyEnv, Episode, ExploreEnv, GroundView, TaskShared};
pub use oracle::{Oracle, OracleConfig, OracleKind, make_oracle};
pub use recovery::{Recovering, Recovery, RecoveryConfig};
pub use saved::SavedMap;
pub use spaces::{BoxSpace, Discrete};
pub use step_policy::{StepAgent, StepPolicyKind, make_step_policy};
pub use vec_env::{AutoReset, VecEnv, VecStep};

use crate::config::Validate;
use crate::error::{Error, Result, check_range};
use crate::goal::NbvConfig;
use crate::grid::MapConfig;
use crate::robot::{Mode, RobotConfig};
use serde::{Deserialize, Serialize};

/// The 9 actions (SPEC §10): 0 = stay, 1 + k = move to the neighbouring ground cell
/// `grid::NEIGHBOURS8[k]`.
pub const N_ACTIONS: usize = 9;

/// What the reward measures (SPEC §10).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    /// Newly discovered ground, in m² (= 1 m ground cells).
    Coverage,
    /// Increase of the predicted-quality heatmap's total.
    Quality,
}

impl TaskKind {
    /// The task's name in presets and reports: `coverage` or `quality`.
    pub fn name(&self) -> &'static str {
        match self {
            TaskKind::Coverage => "coverage",
            TaskKind::Quality => "quality",
        }
    }
}

/// Reward constants (SPEC §10): `scale` × the increase of the task's measure, minus the
/// penalties. The defaults are the thesis's reward; `revisit`, `remaining_weight` and
/// `time_cost` select variants that read only what the robot knows (never the ground truth).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Multiplies the increase of the task's measure.
    pub scale: f64,
    /// Subtracted when the action is `stay`.
    pub stay_penalty: f64,
    /// Subtracted when a move is refused (into an occupied, inflated or unknown cell, or the
    /// world's true obstacles): the robot does not move.
    pub collision_penalty: f64,
    /// Diminishing returns per cuboid (`quality` only): a ground cuboid's change of predicted
    /// quality is paid × `revisit`^k, k = the earlier steps in which its quality rose. 1 = the
    /// thesis's reward (every change paid in full).
    pub revisit: f64,
    /// Pay each step's gain × (max_steps − t + 1) / max_steps at step t: the undiscounted
    /// return is then the area under the measure over the whole step budget, an episode that
    /// ends early keeping its last value (the predicted counterpart of `qroi_auc`), so reaching
    /// `stop_discovered` forfeits nothing and late re-observation pays little.
    pub remaining_weight: bool,
    /// Subtracted every step.
    pub time_cost: f64,
    /// `quality` in 3D: the measure is the predicted quality of every cuboid layer of the
    /// mapped height (the region of interest's layers, as `qroi` counts them), not only the
    /// ground layer's heatmap (SPEC §8).
    pub all_layers: bool,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            scale: 1.0,
            stay_penalty: 0.1,
            collision_penalty: 1.0,
            revisit: 1.0,
            remaining_weight: false,
            time_cost: 0.0,
            all_layers: false,
        }
    }
}

/// Observation options (SPEC §10).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationConfig {
    /// Add one channel per viewpoint statistic: ln(1 + n_obs)/ln(1 + n_obs_max), r_min over the
    /// max range, n_Ω/32, σ_θ.
    pub stat_channels: bool,
    /// The n_obs at which the n_obs channel reaches 1 (larger counts are capped).
    pub n_obs_max: f32,
    /// Add one channel holding the share of the step budget used, step / max_steps (so that a
    /// value can depend on time, as it does with `reward.remaining_weight`).
    pub time_channel: bool,
    /// 3D: add one predicted-quality channel per cuboid layer above the ground (after the
    /// statistics, before the time channel).
    pub layer_channels: bool,
    /// Add one channel holding, for each free 1 m cell, the breadth-first steps over free
    /// cells to the nearest frontier cell (SPEC §9: free with an unknown 8-neighbour) divided
    /// by the grid's longer side, capped at 1; 1 where no frontier is reachable and on cells
    /// that are not free (last, after the time channel).
    pub frontier_channel: bool,
    /// The observation's element type in the Python envs: `float32` in [0, 1], or `uint8` in
    /// [0, 255] (the value × 255, rounded; Atari's and EnvPool's convention, what Stable-
    /// Baselines3's CnnPolicy expects, 4 × less replay memory). The Rust envs, the trainer and
    /// the policies compute in float32 either way.
    pub dtype: ObsDtype,
}

/// The element type of the Python envs' observations (`[observation] dtype`).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ObsDtype {
    /// float32 in [0, 1].
    #[default]
    Float32,
    /// uint8 in [0, 255]: the float32 value × 255, rounded.
    Uint8,
}

impl ObsDtype {
    /// The NumPy name: `float32` or `uint8`.
    pub fn name(self) -> &'static str {
        match self {
            ObsDtype::Float32 => "float32",
            ObsDtype::Uint8 => "uint8",
        }
    }
}

impl Default for ObservationConfig {
    fn default() -> Self {
        ObservationConfig {
            stat_channels: false,
            n_obs_max: 1000.0,
            time_channel: false,
            layer_channels: false,
            frontier_channel: false,
            dtype: ObsDtype::Float32,
        }
    }
}

/// A task preset (configs/tasks/*.toml).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// The task's name in reports and the evaluation's `task` column (default
    /// `<task>-<dims>d`, e.g. `quality-2d`): a variant that changes what is measured (the
    /// budget, the stop) names itself, so that its evaluations are not merged with the
    /// original's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// What the reward measures.
    pub task: TaskKind,
    /// 2 or 3: the dimension of the map and statistics (2D needs a planar lidar).
    pub dims: usize,
    /// `teleport` (a scan every `robot.teleport_step` along the move) or `husky`.
    #[serde(default = "d_control")]
    pub control: Mode,
    /// World assets an episode draws from (its seed picks one and the placement).
    #[serde(default = "d_worlds")]
    pub worlds: Vec<String>,
    /// World density: `sparse` or `dense` (SPEC §1).
    #[serde(default = "d_sparsity")]
    pub sparsity: String,
    /// Lidar preset or file (planar for a 2D task, 3D for a 3D one; SPEC §2).
    pub lidar: String,
    /// Localization noise level (SPEC §2, 0–2).
    #[serde(default)]
    pub noise: usize,
    /// Step budget: an episode is truncated after this many steps.
    pub max_steps: usize,
    /// Terminated once this share of the ground plane's region of interest is discovered.
    #[serde(default = "d_stop")]
    pub stop_discovered: f64,
    /// The heatmap's predictor: `default-2d`, `default-3d` or a file.
    #[serde(default)]
    pub predictor: Option<String>,
    /// Reward constants and variants.
    #[serde(default)]
    pub reward: RewardConfig,
    /// Observation options.
    #[serde(default)]
    pub observation: ObservationConfig,
    /// Map constants (SPEC §3–§4).
    #[serde(default)]
    pub map: MapConfig,
    /// Robot constants (SPEC §2).
    #[serde(default)]
    pub robot: RobotConfig,
    /// The baselines' constants (and the 1 m grid's `min_known`).
    #[serde(default)]
    pub policy: NbvConfig,
    /// The evaluation oracles' constants (`oracle-1`, `oracle-nbv`; SPEC §11).
    #[serde(default)]
    pub oracle: OracleConfig,
}

fn d_control() -> Mode {
    Mode::Teleport
}
fn d_worlds() -> Vec<String> {
    ["rect", "cross", "helicoid", "tree"].map(String::from).to_vec()
}
fn d_sparsity() -> String {
    "sparse".into()
}
fn d_stop() -> f64 {
    0.7
}

impl Validate for TaskConfig {
    fn validate(&self, f: &str) -> Result<()> {
        if self.dims != 2 && self.dims != 3 {
            return Err(Error::input(format!("{f}: `dims` = {} (allowed: 2, 3)", self.dims)));
        }
        if let Some(n) = &self.name
            && (n.is_empty() || n.contains([',', '"', '\n', '\r']))
        {
            return Err(Error::input(format!(
                "{f}: `name` = {n:?} (allowed: a non-empty name without commas, quotes or line breaks)"
            )));
        }
        if self.worlds.is_empty() {
            return Err(Error::input(format!(
                "{f}: `worlds` is empty (allowed: rect, cross, helicoid, tree)"
            )));
        }
        for w in &self.worlds {
            let name = format!("{w}-{}-1", self.sparsity);
            if crate::config::preset_text("worlds", &name).is_none() {
                return Err(Error::input(format!(
                    "{f}: `worlds` / `sparsity`: no world preset `{name}` (allowed assets: rect, cross, helicoid, tree; sparsity: sparse, dense)"
                )));
            }
        }
        if crate::config::preset_text("lidars", &self.lidar).is_none() && !crate::config::is_path(&self.lidar)
        {
            return Err(Error::input(format!(
                "{f}: `lidar` = `{}` (allowed: {})",
                self.lidar,
                crate::config::preset_names("lidars").join(", ")
            )));
        }
        check_range(f, "noise", self.noise, 0, self.robot.localization.len().saturating_sub(1))?;
        check_range(f, "max_steps", self.max_steps, 1, 1_000_000)?;
        check_range(f, "stop_discovered", self.stop_discovered, 0.01, 1.0)?;
        check_range(f, "reward.scale", self.reward.scale, 0.0, 1e9)?;
        check_range(f, "reward.stay_penalty", self.reward.stay_penalty, 0.0, 1e9)?;
        check_range(f, "reward.collision_penalty", self.reward.collision_penalty, 0.0, 1e9)?;
        check_range(f, "reward.revisit", self.reward.revisit, 0.0, 1.0)?;
        check_range(f, "reward.time_cost", self.reward.time_cost, 0.0, 1e9)?;
        if self.dims == 2 && (self.reward.all_layers || self.observation.layer_channels) {
            return Err(Error::input(format!(
                "{f}: `reward.all_layers` / `observation.layer_channels` need a 3D task (dims = 3): a 2D map has one layer"
            )));
        }
        check_range(f, "observation.n_obs_max", self.observation.n_obs_max, 1.0, 1e9)?;
        self.map.validate(f)?;
        self.robot.validate(f)?;
        self.policy.validate(f)?;
        self.oracle.validate(f)
    }
}

impl TaskConfig {
    /// The task's name: `name`, else that of its kind and dimension (`quality-2d`,
    /// `coverage-3d`, ...).
    pub fn preset_name(&self) -> String {
        self.name.clone().unwrap_or_else(|| format!("{}-{}d", self.task.name(), self.dims))
    }

    /// Observation channels: heatmap, occupancy, robot, and if asked the four statistics, the
    /// upper layers' heatmaps, the time channel and the frontier channel.
    pub fn channels(&self) -> usize {
        let layers = if self.observation.layer_channels { self.layers() - 1 } else { 0 };
        3 + if self.observation.stat_channels { 4 } else { 0 }
            + layers
            + self.observation.time_channel as usize
            + self.observation.frontier_channel as usize
    }

    /// Cuboid layers of the mapped height (1 in 2D).
    pub fn layers(&self) -> usize {
        if self.dims == 2 {
            return 1;
        }
        ((self.map.height / self.map.cuboid_size()) as f64 - 1e-6).ceil().max(1.0) as usize
    }
}

/// What `reset` and `step` report besides the observation (Gymnasium's `info`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Info {
    /// Which of the 9 actions are allowed: stay, and moves into known free, non-lethal cells.
    pub action_mask: [bool; N_ACTIONS],
    /// Share of the region of interest's ground known (SPEC §3).
    pub discovered: f64,
    /// Sum of the predicted-quality heatmap.
    pub heatmap_total: f64,
    /// The last action was refused (the robot did not move).
    pub collision: bool,
    /// Steps taken in this episode.
    pub step: usize,
    /// The robot's ground cell and position (metres).
    pub cell: [usize; 2],
    /// The robot's position, metres.
    pub position: [f32; 2],
    /// Index into `TaskConfig::worlds` and the placement seed of this episode's world.
    pub asset: usize,
    /// The placement seed of this episode's world.
    pub world_seed: u64,
    /// Sum of this episode's rewards so far.
    pub episode_return: f64,
}

/// The outcome of one step (Gymnasium's 5-tuple, the observation written by the caller's
/// buffer or returned beside it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Transition {
    /// The step's reward (SPEC §10).
    pub reward: f64,
    /// The discovered ratio reached `stop_discovered`: the episode ended.
    pub terminated: bool,
    /// The step budget `max_steps` ran out before termination.
    pub truncated: bool,
    /// The info after the step.
    pub info: Info,
}

/// Options of `reset` (Gymnasium's `options`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ResetOptions {
    /// Force the world asset (index into `TaskConfig::worlds`) instead of drawing it.
    pub asset: Option<usize>,
    /// Force the placement seed instead of deriving it from the episode seed.
    pub world_seed: Option<u64>,
}

/// A Gymnasium-shaped environment. `reset_into`/`step_into` write the observation into a
/// caller's buffer (the vectorised env's contiguous one); `reset`/`step` allocate it.
pub trait Env: Send {
    /// The actions: `Discrete(N_ACTIONS)`.
    fn action_space(&self) -> Discrete;
    /// The observations: C × H × W over the ground plane, values in [0, 1] (SPEC §10).
    fn observation_space(&self) -> BoxSpace;
    /// Start an episode; `None` continues the env's own seed sequence.
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info>;
    /// Take `action` (an error if out of range or before `reset` / after the episode ended).
    fn step_into(&mut self, action: usize, obs: &mut [f32]) -> Result<Transition>;
    /// RGB picture: map, heatmap, robot and trajectory.
    fn render(&self) -> image::RgbImage;

    /// `reset_into` with a fresh observation buffer; returns the observation and the info.
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(Vec<f32>, Info)> {
        let mut obs = vec![0.0; self.observation_space().len()];
        let info = self.reset_into(seed, options, &mut obs)?;
        Ok((obs, info))
    }

    /// Gymnasium's `(obs, reward, terminated, truncated, info)`.
    fn step(&mut self, action: usize) -> Result<(Vec<f32>, f64, bool, bool, Info)> {
        let mut obs = vec![0.0; self.observation_space().len()];
        let t = self.step_into(action, &mut obs)?;
        Ok((obs, t.reward, t.terminated, t.truncated, t.info))
    }
}

/// Load a task preset (`quality-2d`, ...) or file.
pub fn load(arg: &str) -> Result<(TaskConfig, String)> {
    crate::config::load::<TaskConfig>("tasks", arg)
}

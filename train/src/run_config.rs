//! `configs/train/*.toml`: a training run's config, its defaults and ranges, and the task it
//! trains on.

use super::*;

/// A training run (configs/train/*.toml).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Task preset (coverage-2d, …) or file.
    pub task: String,
    /// Override of the task's `max_steps` (short episodes for smoke runs).
    #[serde(default)]
    pub max_steps: Option<usize>,
    /// Seed of the run: initial weights, the loop's RNG, the envs' episode seeds, demonstrators.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Envs stepped together (the search's batch).
    #[serde(default = "d_envs")]
    pub envs: usize,
    /// Gradient steps of the whole run.
    pub learner_steps: u64,
    /// Env steps (over all envs) per gradient step once training has started.
    #[serde(default = "d_ratio")]
    pub env_steps_per_update: f64,
    /// Replay positions before the first gradient step.
    #[serde(default = "d_warmup")]
    pub warmup_positions: usize,
    /// Gradient steps between rows of metrics.csv / TensorBoard points.
    #[serde(default = "d_log")]
    pub log_every: u64,
    /// Learner steps between checkpoints (and at the end of the run).
    #[serde(default = "d_ckpt")]
    pub checkpoint_every: u64,
    /// Checkpoints kept (the oldest are deleted).
    #[serde(default = "d_keep")]
    pub keep_checkpoints: usize,
    /// pUCT visit-count temperature by learner step: [[from_step, T], …] (the paper's
    /// 1 → 0.5 → 0.25); ignored by the Gumbel root, whose noise explores.
    #[serde(default = "d_temperature")]
    pub temperature: Vec<[f64; 2]>,
    /// Self-play (and reanalyse) search settings, `[search]`.
    #[serde(default)]
    pub search: SearchConfig,
    /// Network sizes, `[net]`.
    #[serde(default)]
    pub net: NetConfig,
    /// Learner and replay settings, `[learner]`.
    #[serde(default)]
    pub learner: LearnerConfig,
    /// Demonstrations: some envs' games played by a baseline instead of the search.
    #[serde(default)]
    pub demo: Option<DemoConfig>,
    /// The recovery behaviour in self-play (`[recovery]`, the rule of `muzero+recovery:PATH`):
    /// a self-play game whose discovered ratio has grown by less than `min_gain` over `window`
    /// steps is driven by the planner until it has, each of those steps recorded with the
    /// planner's action as the policy target (a one-hot), so that stalled games do not fill
    /// the replay buffer and the network learns the way out of them.
    #[serde(default)]
    pub recovery: Option<RecoveryConfig>,
}

/// Demonstration games (`[demo]`): the first `envs` envs play their games with a step policy
/// (a goal policy through the planner, or `random`) until learner step `until_step`; each step
/// is recorded with the policy's action as the policy target (a one-hot) and the search's root
/// value, so the learner imitates it and learns its values from the rewards it collects. The
/// baselines read only the robot's map, so their games are fair training data.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DemoConfig {
    /// A step policy: `closest-frontier`, `nbv-rmin`, … (`sylva eval --task` names).
    pub policy: String,
    /// How many envs (the first ones) play demonstration games.
    pub envs: usize,
    /// Games that start at or after this learner step are all self-play.
    pub until_step: u64,
}

fn d_seed() -> u64 {
    1
}
fn d_envs() -> usize {
    16
}
fn d_ratio() -> f64 {
    4.0
}
fn d_warmup() -> usize {
    500
}
fn d_log() -> u64 {
    10
}
fn d_ckpt() -> u64 {
    1000
}
fn d_keep() -> usize {
    3
}
fn d_temperature() -> Vec<[f64; 2]> {
    vec![[0.0, 1.0], [5000.0, 0.5], [10000.0, 0.25]]
}

impl Validate for TrainConfig {
    fn validate(&self, file: &str) -> Result<()> {
        check_range(file, "envs", self.envs, 1, 4096)?;
        check_range(file, "learner_steps", self.learner_steps, 1, 1 << 40)?;
        check_range(file, "env_steps_per_update", self.env_steps_per_update, 1e-3, 1e6)?;
        check_range(file, "warmup_positions", self.warmup_positions, 1, 100_000_000)?;
        check_range(file, "log_every", self.log_every, 1, 1 << 40)?;
        check_range(file, "checkpoint_every", self.checkpoint_every, 1, 1 << 40)?;
        check_range(file, "keep_checkpoints", self.keep_checkpoints, 1, 1000)?;
        if let Some(m) = self.max_steps {
            check_range(file, "max_steps", m, 1, 1_000_000)?;
        }
        if self.temperature.is_empty() || self.temperature.iter().any(|[s, t]| *s < 0.0 || *t < 0.0) {
            return Err(Error::input(format!(
                "{file}: `temperature` must be a non-empty list of [from_step ≥ 0, T ≥ 0]"
            )));
        }
        if self.warmup_positions > self.learner.replay_capacity {
            return Err(Error::input(format!(
                "{file}: `warmup_positions` = {} exceeds `learner.replay_capacity` = {}",
                self.warmup_positions, self.learner.replay_capacity
            )));
        }
        if let Some(r) = &self.recovery {
            r.rule(file, "recovery")?;
        }
        if let Some(d) = &self.demo {
            StepPolicyKind::parse(&d.policy)
                .map_err(|e| Error::input(format!("{file}: `demo.policy`: {e}")))?;
            check_range(file, "demo.envs", d.envs, 1, self.envs)?;
            check_range(file, "demo.until_step", d.until_step, 0, 1 << 40)?;
        }
        self.search.validate(file)?;
        self.net.validate(file)?;
        self.learner.validate(file)
    }
}

impl TrainConfig {
    /// The temperature at learner step `step`.
    pub fn temperature_at(&self, step: u64) -> f64 {
        self.temperature.iter().filter(|[s, _]| *s <= step as f64).map(|[_, t]| *t).next_back().unwrap_or(1.0)
    }
}

/// Load a training config: a file, a preset name (`smoke`) or `configs/train/<name>.toml`
/// (read from the embedded presets when the file is not there).
pub fn load_config(arg: &str) -> Result<(TrainConfig, String)> {
    config::load::<TrainConfig>("train", arg)
}

/// The task with the run's overrides, validated.
pub fn task_config(cfg: &TrainConfig) -> Result<(TaskConfig, String)> {
    let (mut task, label) = sylva_env::rl::load(&cfg.task)?;
    if let Some(m) = cfg.max_steps {
        task.max_steps = m;
    }
    task.validate(&label)?;
    Ok((task, label))
}

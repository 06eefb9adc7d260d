//! `sylva train`: MuZero self-play on the RL env (a `VecEnv` stepped in parallel, one batched
//! search per step for all envs) feeding a bounded prioritised replay buffer, and the learner.
//! Self-play and learning alternate in one loop at a fixed ratio (`env_steps_per_update`), so a
//! seed and config give the same run on any thread count; logs go to TensorBoard event files,
//! `metrics.csv` and the resolved configs.

#![warn(missing_docs)]

pub mod checkpoint;
pub mod distributed;
pub mod export;
pub mod tb;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use sylva_agent::learner::{Learner, LearnerConfig, Losses};
use sylva_agent::mcts::{Search, SearchConfig};
use sylva_agent::net::{IoSpec, NetConfig};
use sylva_agent::replay::{Game, Replay};
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::task::{
    Agent, AnyEnv, AutoReset, Env, Recovering, Recovery, RecoveryConfig, StepAgent, StepPolicyKind,
    TaskConfig, TaskShared, VecEnv,
};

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
    let (mut task, label) = sylva_env::task::load(&cfg.task)?;
    if let Some(m) = cfg.max_steps {
        task.max_steps = m;
    }
    task.validate(&label)?;
    Ok((task, label))
}

/// The observation and action shape of `shared`'s task (from a probe env).
fn io_of(shared: &std::sync::Arc<TaskShared>) -> Result<IoSpec> {
    let probe = AnyEnv::new(shared.clone())?;
    let s = probe.observation_space();
    Ok(IoSpec {
        channels: s.shape[0],
        height: s.shape[1],
        width: s.shape[2],
        actions: probe.action_space().n,
    })
}

/// The columns of metrics.csv (the TensorBoard tags, after `step`, `env_steps`, `time_s`).
pub const METRICS: [&str; 10] = [
    "loss/total",
    "loss/value",
    "loss/policy",
    "loss/reward",
    "episode/return",
    "episode/coverage",
    "episode/q",
    "episode/count",
    "speed/sims_per_s",
    "speed/env_steps_per_s",
];

/// One metrics row.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Row {
    /// Learner steps taken.
    pub step: u64,
    /// Env steps taken, over all envs.
    pub env_steps: u64,
    /// Training wall-clock seconds, earlier processes of a resumed run included.
    pub time_s: f64,
    /// Values in `METRICS` order; NaN where nothing was measured (no episode ended).
    pub values: [f64; 10],
}

/// What a finished episode reports.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct EpisodeStats {
    /// The episode's return: the sum of its rewards.
    pub ret: f64,
    /// Discovered ratio of the ground plane at the episode's end (SPEC §3), in [0, 1].
    pub coverage: f64,
    /// Q (eq 6.5, SPEC §5) of the final map against the ground truth; NaN when not measured.
    pub q: f64,
}

/// A demonstrator for one env (its dimension's step policy).
enum Demo {
    D2(StepAgent<2>),
    D3(StepAgent<3>),
}

impl Demo {
    fn new(kind: StepPolicyKind, dims: usize, seed: u64) -> Demo {
        if dims == 2 { Demo::D2(StepAgent::new(kind, seed)) } else { Demo::D3(StepAgent::new(kind, seed)) }
    }

    /// The demonstrator's action in `env`, whose observation is `obs`.
    fn act(&mut self, env: &AnyEnv, obs: &[f32]) -> Result<usize> {
        match (self, env) {
            (Demo::D2(p), AnyEnv::D2(e)) => p.act(&e.turn(obs).expect("an episode")),
            (Demo::D3(p), AnyEnv::D3(e)) => p.act(&e.turn(obs).expect("an episode")),
            _ => unreachable!("a demonstrator has its env's dimension"),
        }
    }

    fn reset(&mut self) {
        match self {
            Demo::D2(p) => p.forget(),
            Demo::D3(p) => p.forget(),
        }
    }
}

/// The recovery of one self-play game (its env's dimension).
enum Rescue {
    D2(Recovering<2>),
    D3(Recovering<3>),
}

impl Rescue {
    fn new(rule: Recovery, dims: usize, seed: u64) -> Rescue {
        if dims == 2 {
            Rescue::D2(Recovering::new(rule, seed))
        } else {
            Rescue::D3(Recovering::new(rule, seed))
        }
    }

    /// The planner's action for the game's next step, if a recovery drives it (`discovered`:
    /// the game's discovered ratio after each step so far).
    fn act(&mut self, env: &AnyEnv, obs: &[f32], discovered: &[f64]) -> Result<Option<usize>> {
        let t = discovered.len() - 1;
        match (self, env) {
            (Rescue::D2(r), AnyEnv::D2(e)) => {
                r.active(t, |k| discovered[k]).map(|p| p.act(&e.turn(obs).expect("an episode"))).transpose()
            }
            (Rescue::D3(r), AnyEnv::D3(e)) => {
                r.active(t, |k| discovered[k]).map(|p| p.act(&e.turn(obs).expect("an episode"))).transpose()
            }
            _ => unreachable!("a recovery has its env's dimension"),
        }
    }
}

/// Self-play: the envs, the games in progress and the search.
struct SelfPlay {
    venv: VecEnv<AnyEnv>,
    games: Vec<Game>,
    /// The env's next step is its reset (NEXT_STEP autoreset) after an ended episode.
    resetting: Vec<bool>,
    masks: Vec<[bool; 9]>,
    search: Search,
    frames: usize,
    frame_len: usize,
    input_len: usize,
    stacked: Vec<f32>,
    sims: u64,
    search_secs: f64,
    /// The demonstrators of the first `demo.envs` envs, and which games in progress are theirs.
    demos: Vec<Demo>,
    pub(crate) in_demo: Vec<bool>,
    demo_until: u64,
    /// The recovery rule, each self-play game's recovery and discovered ratio after each step.
    recovery: Option<Recovery>,
    rescues: Vec<Option<Rescue>>,
    discovered: Vec<Vec<f64>>,
    dims: usize,
}

impl SelfPlay {
    fn new(shared: std::sync::Arc<TaskShared>, cfg: &TrainConfig, io: IoSpec) -> Result<Self> {
        let envs = (0..cfg.envs).map(|_| AnyEnv::new(shared.clone())).collect::<Result<Vec<_>>>()?;
        let mut venv = VecEnv::new(envs, AutoReset::NextStep)?;
        let infos = venv.reset(cfg.seed)?;
        let frame_len = io.channels * io.height * io.width;
        let input_len = cfg.net.input_planes(&io) * io.height * io.width;
        let mut games: Vec<Game> = (0..cfg.envs).map(|_| Game::new(frame_len, io.actions)).collect();
        for (i, g) in games.iter_mut().enumerate() {
            g.push_frame(&venv.obs[i * frame_len..(i + 1) * frame_len]);
        }
        let dims = venv.envs[0].shared().cfg.dims;
        let demos: Vec<Demo> = match &cfg.demo {
            Some(d) => {
                let kind = StepPolicyKind::parse(&d.policy)?;
                (0..d.envs)
                    .map(|i| Demo::new(kind, dims, sylva_env::seeds::demonstrator(cfg.seed, i)))
                    .collect()
            }
            None => Vec::new(),
        };
        let demo_until = cfg.demo.as_ref().map_or(0, |d| d.until_step);
        let recovery = cfg.recovery.as_ref().map(|r| r.rule("train config", "recovery")).transpose()?;
        let mut sp = SelfPlay {
            in_demo: (0..cfg.envs).map(|i| i < demos.len() && demo_until > 0).collect(),
            demos,
            demo_until,
            recovery,
            rescues: (0..cfg.envs).map(|_| None).collect(),
            discovered: infos.iter().map(|i| vec![i.discovered]).collect(),
            dims,
            masks: infos.iter().map(|i| i.action_mask).collect(),
            venv,
            games,
            resetting: vec![false; cfg.envs],
            search: Search::new(cfg.search.clone(), cfg.envs, cfg.net.latent, io.actions),
            frames: cfg.net.frames,
            frame_len,
            input_len,
            stacked: vec![0.0; cfg.envs * input_len],
            sims: 0,
            search_secs: 0.0,
        };
        for i in 0..cfg.envs {
            sp.rescue_for(i);
        }
        Ok(sp)
    }

    /// Replay a restored game whose chooser holds a plan (a demonstration, or a self-play game
    /// with a recovery): env `i` is at its episode's start; the demonstrator, or the recovery
    /// when it drives, chooses each step again (so that its plan is what it was) and must
    /// choose the recorded action.
    pub(crate) fn replay_game(&mut self, i: usize, start_discovered: f64, actions: &[u8]) -> Result<()> {
        let demo = self.in_demo[i] && i < self.demos.len();
        if demo {
            self.demos[i].reset();
        }
        let mut discovered = vec![start_discovered];
        for &a in actions {
            let env = &self.venv.envs[i];
            let obs = self.venv.obs_of(i);
            let again = if demo {
                Some(self.demos[i].act(env, obs)?)
            } else {
                self.rescues[i].as_mut().map(|r| r.act(env, obs, &discovered)).transpose()?.flatten()
            };
            if let Some(again) = again.filter(|&b| b != a as usize) {
                return Err(Error::input(format!(
                    "env {i}: the {} chose {again} where the saved game has {a}",
                    if demo { "demonstrator" } else { "recovery" }
                )));
            }
            let obs = &mut self.venv.obs[i * self.frame_len..(i + 1) * self.frame_len];
            discovered.push(self.venv.envs[i].step_into(a as usize, obs)?.info.discovered);
        }
        self.discovered[i] = discovered;
        Ok(())
    }

    /// A new game of env `i` starts (its chooser and recovery with it).
    fn start_game(&mut self, i: usize, discovered: f64, learner_steps: u64) {
        if let Some(d) = self.demos.get_mut(i) {
            d.reset();
            self.in_demo[i] = learner_steps < self.demo_until;
        }
        self.rescue_for(i);
        self.discovered[i] = vec![discovered];
    }

    /// Env `i`'s game gets its recovery (none for a demonstration), seeded by where the env is.
    pub(crate) fn rescue_for(&mut self, i: usize) {
        let seed = sylva_env::seeds::recovery(self.venv.seed(), i, self.venv.episode(i));
        self.rescues[i] = self.recovery.filter(|_| !self.in_demo[i]).map(|r| Rescue::new(r, self.dims, seed));
    }

    /// Whether env `i`'s game in progress is replayed through its chooser on a restore.
    pub(crate) fn replays_through_chooser(&self, i: usize) -> bool {
        (self.in_demo[i] && i < self.demos.len()) || (self.recovery.is_some() && !self.in_demo[i])
    }

    /// One step of every env: search, act, record; returns the games that ended.
    fn step(
        &mut self,
        model: &mut sylva_agent::learner::AgentModel,
        temperature: f64,
        rng: &mut ChaCha8Rng,
        learner_steps: u64,
    ) -> Result<Vec<(Game, EpisodeStats)>> {
        let (n, a_n) = (self.games.len(), 9);
        for (i, g) in self.games.iter().enumerate() {
            let out = &mut self.stacked[i * self.input_len..(i + 1) * self.input_len];
            match g.frames_len() {
                // Resetting (its action is ignored): nothing to stack.
                0 => out.fill(0.0),
                f => g.stacked(f - 1, self.frames, out),
            }
        }
        let masks: Vec<bool> = self.masks.iter().flat_map(|m| m.iter().copied()).collect();
        let t0 = Instant::now();
        let mut res = self.search.run(model, &self.stacked, &masks, true, temperature, rng);
        self.search_secs += t0.elapsed().as_secs_f64();
        self.sims += (n * self.search.cfg.simulations) as u64;
        if !self.demos.is_empty() {
            // The demonstrators choose in parallel (an NBV decision takes tens of ms in 3D).
            use rayon::prelude::*;
            let (venv, in_demo, resetting) = (&self.venv, &self.in_demo, &self.resetting);
            let acts: Vec<Option<usize>> = self
                .demos
                .par_iter_mut()
                .enumerate()
                .map(|(i, d)| {
                    (in_demo[i] && !resetting[i]).then(|| d.act(&venv.envs[i], venv.obs_of(i))).transpose()
                })
                .collect::<Result<_>>()?;
            for (i, a) in acts.into_iter().enumerate() {
                if let Some(a) = a {
                    res.action[i] = a;
                    let p = &mut res.policy[i * a_n..(i + 1) * a_n];
                    p.fill(0.0);
                    p[a] = 1.0;
                }
            }
        }
        // A recovery drives a stalled self-play game (the planner is fast: in sequence).
        for i in 0..n {
            if self.resetting[i] {
                continue;
            }
            let (venv, discovered) = (&self.venv, &self.discovered);
            let a = self.rescues[i]
                .as_mut()
                .map(|r| r.act(&venv.envs[i], venv.obs_of(i), &discovered[i]))
                .transpose()?
                .flatten();
            if let Some(a) = a {
                res.action[i] = a;
                let p = &mut res.policy[i * a_n..(i + 1) * a_n];
                p.fill(0.0);
                p[a] = 1.0;
            }
        }
        let step = self.venv.step(&res.action)?;
        let mut ended = Vec::new();
        for i in 0..n {
            let obs = &self.venv.obs[i * self.frame_len..(i + 1) * self.frame_len];
            if self.resetting[i] {
                // This step was the reset: a new game from its first observation.
                self.resetting[i] = false;
                self.games[i] = Game::new(self.frame_len, a_n);
                self.games[i].push_frame(obs);
                self.start_game(i, step.infos[i].discovered, learner_steps);
            } else {
                let g = &mut self.games[i];
                g.push_step(
                    &masks[i * a_n..(i + 1) * a_n],
                    &res.policy[i * a_n..(i + 1) * a_n],
                    res.value[i],
                    res.action[i],
                    step.rewards[i] as f32,
                );
                g.push_frame(obs);
                self.discovered[i].push(step.infos[i].discovered);
                if step.terminated[i] || step.truncated[i] {
                    g.terminated = step.terminated[i];
                    let info = &step.infos[i];
                    let q = self.venv.envs[i].measure_q().unwrap_or(f64::NAN);
                    let stats = EpisodeStats { ret: info.episode_return, coverage: info.discovered, q };
                    ended.push((std::mem::replace(g, Game::new(self.frame_len, a_n)), stats));
                    self.resetting[i] = true;
                }
            }
            self.masks[i] = step.infos[i].action_mask;
        }
        Ok(ended)
    }
}

/// Where a run writes, and how it ended.
pub struct RunDir {
    /// The run folder (`runs/NAME`).
    pub root: PathBuf,
    /// The learner step at which a stop request ended the run (a checkpoint of that moment was
    /// written; `--resume` continues it exactly); None when it ran to `learner_steps`.
    pub stopped_at: Option<u64>,
}

impl RunDir {
    /// `metrics.csv`: one row per logged learner step.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.csv")
    }
    /// `tb/`: the TensorBoard event files.
    pub fn tb(&self) -> PathBuf {
        self.root.join("tb")
    }
}

/// Write `text` to `path` atomically (temp file, then rename).
fn write_file(path: &Path, text: &str) -> Result<()> {
    sylva_env::io::write_atomic(path, |w| w.write_all(text.as_bytes()))
}

/// Train from scratch into `out` (which must not exist or be empty). `progress(step, total,
/// row)` is called after every logged row. Stops early, with a checkpoint, when the process's
/// stop flag is raised (`sylva_core::stop`: the binary raises it on SIGINT or SIGTERM).
pub fn train(cfg: &TrainConfig, out: &Path, progress: impl FnMut(u64, u64, &Row)) -> Result<RunDir> {
    train_until(cfg, out, sylva_core::stop::flag(), progress)
}

/// `train`, stopping early (with a checkpoint) once `stop` is set.
pub fn train_until(
    cfg: &TrainConfig,
    out: &Path,
    stop: &AtomicBool,
    progress: impl FnMut(u64, u64, &Row),
) -> Result<RunDir> {
    // A run folder that holds nothing but its lock file counts as empty.
    let busy = |d: &Path| {
        d.read_dir().map(|mut d| d.any(|e| e.map_or(true, |e| e.file_name() != ".lock"))).unwrap_or(true)
    };
    if out.exists() && busy(out) {
        return Err(Error::input(format!(
            "--out {}: exists and is not empty (choose a new run folder, or --resume it)",
            out.display()
        )));
    }
    let mut t = Trainer::new(cfg, out)?;
    t.run(stop, progress)?;
    Ok(t.dir)
}

/// Continue the newest valid checkpoint of `out` (say which with `said(step)`), up to
/// `cfg.learner_steps`; stops early as `train` does.
pub fn resume(
    cfg: &TrainConfig,
    out: &Path,
    said: impl FnOnce(u64),
    warn: impl FnMut(&str),
    progress: impl FnMut(u64, u64, &Row),
) -> Result<RunDir> {
    resume_until(cfg, out, sylva_core::stop::flag(), said, warn, progress)
}

/// `resume`, stopping early (with a checkpoint) once `stop` is set.
pub fn resume_until(
    cfg: &TrainConfig,
    out: &Path,
    stop: &AtomicBool,
    said: impl FnOnce(u64),
    warn: impl FnMut(&str),
    progress: impl FnMut(u64, u64, &Row),
) -> Result<RunDir> {
    let mut t = Trainer::new(cfg, out)?;
    let step = checkpoint::load_newest(&mut t, warn)?;
    said(step);
    t.run(stop, progress)?;
    Ok(t.dir)
}

/// Everything a run holds; a checkpoint saves all of it.
pub struct Trainer {
    /// The run's resolved config.
    pub cfg: TrainConfig,
    /// Where the run writes.
    pub dir: RunDir,
    /// Observation and action shape of the task's env.
    pub io: IoSpec,
    /// Network, optimiser and learner step count.
    pub learner: Learner,
    /// The prioritised replay buffer of finished games.
    pub replay: Replay,
    sp: SelfPlay,
    /// The loop's RNG (search noise, action draws, replay sampling), saved in checkpoints.
    pub rng: ChaCha8Rng,
    /// Env steps taken, over all envs.
    pub env_steps: u64,
    /// Env step count at which the buffer first held `warmup_positions` and training began;
    /// None before.
    pub trained_from: Option<u64>,
    window: Vec<Losses>,
    episodes: Vec<EpisodeStats>,
    /// Training time before this process (resumed runs).
    pub time_before: f64,
    started: Instant,
    /// One trainer per run folder (`DIR/.lock`).
    _lock: sylva_core::out::FolderLock,
}

impl Trainer {
    /// A fresh run in `out`: writes the resolved configs and the metrics header.
    fn new(cfg: &TrainConfig, out: &Path) -> Result<Self> {
        let (task, task_label) = task_config(cfg)?;
        // One TaskShared (worlds, predictor) for the probe and every env.
        let shared = TaskShared::new(task.clone())?;
        let io = io_of(&shared)?;
        cfg.net.encoded(&io)?;
        let learner = Learner::new(cfg.learner.clone(), cfg.net.clone(), io, cfg.seed)?;
        let sp = SelfPlay::new(shared, cfg, io)?;
        std::fs::create_dir_all(out).map_err(|e| Error::user_io(out, e))?;
        let lock = sylva_core::out::FolderLock::acquire(out, "sylva train")?;
        // Holding the lock, no other trainer writes here: a partial checkpoint is a leftover.
        checkpoint::remove_partial(out);
        let dir = RunDir { root: out.to_path_buf(), stopped_at: None };
        let resolved = toml::to_string(cfg).map_err(|e| Error::input(format!("config: {e}")))?;
        write_file(&out.join("config.toml"), &resolved)?;
        let task_text = toml::to_string(&task).map_err(|e| Error::input(format!("{task_label}: {e}")))?;
        write_file(&out.join("task.toml"), &task_text)?;
        if !dir.metrics().exists() {
            write_file(&dir.metrics(), &format!("step,env_steps,time_s,{}\n", METRICS.join(",")))?;
        }
        Ok(Trainer {
            cfg: cfg.clone(),
            io,
            learner,
            replay: Replay::new(
                cfg.learner.replay_capacity,
                cfg.learner.priority_alpha,
                cfg.learner.priority_beta,
            ),
            sp,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            env_steps: 0,
            trained_from: None,
            window: Vec::new(),
            episodes: Vec::new(),
            time_before: 0.0,
            started: Instant::now(),
            dir,
            _lock: lock,
        })
    }

    fn time_s(&self) -> f64 {
        self.time_before + self.started.elapsed().as_secs_f64()
    }

    fn run(&mut self, stop: &AtomicBool, mut progress: impl FnMut(u64, u64, &Row)) -> Result<()> {
        let cfg = self.cfg.clone();
        let mut tbw = tb::EventWriter::create(&self.dir.tb())?;
        if self.learner.steps > 0 {
            // TensorBoard drops what an earlier process logged after this step.
            tbw.restart(self.learner.steps)?;
        }
        let metrics = self.dir.metrics();
        let mut metrics_file = std::fs::OpenOptions::new()
            .append(true)
            .open(&metrics)
            .map_err(|e| Error::user_io(&metrics, e))?;
        let mut model = self.learner.inference();
        let search_cfg = cfg.search.clone();
        let mut next_ckpt = (self.learner.steps / cfg.checkpoint_every + 1) * cfg.checkpoint_every;
        let mut saved: Option<(u64, u64)> = None;
        // Each pass: the gradient steps now due, then one self-play step. Training first means
        // a run stopped at `learner_steps` and resumed with more continues in the same order
        // as one that never stopped.
        loop {
            if let Some(from) = self.trained_from {
                let due = ((self.env_steps - from) as f64 / cfg.env_steps_per_update).floor() as u64 + 1;
                let mut updated = false;
                while self.learner.steps < due.min(cfg.learner_steps) {
                    let re = (cfg.learner.reanalyse_fraction > 0.0).then_some(&search_cfg);
                    self.window.push(self.learner.train_step(&mut self.replay, re, &mut self.rng));
                    updated = true;
                    if self.learner.steps.is_multiple_of(cfg.log_every)
                        || self.learner.steps == cfg.learner_steps
                    {
                        let row = make_row(
                            &self.learner,
                            self.env_steps,
                            self.time_s(),
                            &self.window,
                            &self.episodes,
                            &self.sp,
                        );
                        write_row(&mut tbw, &mut metrics_file, &metrics, &row)?;
                        progress(self.learner.steps, cfg.learner_steps, &row);
                        self.window.clear();
                        self.episodes.clear();
                    }
                }
                if updated {
                    model = self.learner.inference();
                    if self.learner.steps >= next_ckpt || self.learner.steps == cfg.learner_steps {
                        checkpoint::save(self)?;
                        saved = Some((self.learner.steps, self.env_steps));
                        next_ckpt = (self.learner.steps / cfg.checkpoint_every + 1) * cfg.checkpoint_every;
                    }
                }
            }
            if self.learner.steps >= cfg.learner_steps {
                break;
            }
            // A stop between passes: the state a checkpoint here holds is the one a resume
            // starts its loop from, so the resumed run goes on exactly as this one would have.
            if stop.load(Ordering::SeqCst) {
                if saved != Some((self.learner.steps, self.env_steps)) {
                    checkpoint::save(self)?;
                }
                self.dir.stopped_at = Some(self.learner.steps);
                break;
            }
            let temp = cfg.temperature_at(self.learner.steps);
            for (game, stats) in self.sp.step(&mut model, temp, &mut self.rng, self.learner.steps)? {
                self.replay.push(game, cfg.learner.td_steps, cfg.learner.discount);
                self.episodes.push(stats);
            }
            self.env_steps += cfg.envs as u64;
            if self.trained_from.is_none() && self.replay.positions() >= cfg.warmup_positions {
                self.trained_from = Some(self.env_steps);
            }
        }
        tbw.flush()
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn make_row(
    learner: &Learner,
    env_steps: u64,
    time_s: f64,
    window: &[Losses],
    eps: &[EpisodeStats],
    sp: &SelfPlay,
) -> Row {
    make_row_of(learner.steps, env_steps, time_s, window, eps, sp.sims, sp.search_secs)
}

/// A metrics row: the means of the losses and episodes since the last row, the search speed.
fn make_row_of(
    step: u64,
    env_steps: u64,
    time_s: f64,
    window: &[Losses],
    eps: &[EpisodeStats],
    sims: u64,
    search_secs: f64,
) -> Row {
    Row {
        step,
        env_steps,
        time_s,
        values: [
            mean(window.iter().map(|l| l.total)),
            mean(window.iter().map(|l| l.value)),
            mean(window.iter().map(|l| l.policy)),
            mean(window.iter().map(|l| l.reward)),
            mean(eps.iter().map(|e| e.ret)),
            mean(eps.iter().map(|e| e.coverage)),
            mean(eps.iter().map(|e| e.q)),
            eps.len() as f64,
            sims as f64 / search_secs.max(1e-9),
            env_steps as f64 / time_s.max(1e-9),
        ],
    }
}

fn write_row(tbw: &mut tb::EventWriter, f: &mut std::fs::File, metrics: &Path, row: &Row) -> Result<()> {
    let mut line = format!("{},{},{:.3}", row.step, row.env_steps, row.time_s);
    for (tag, &v) in METRICS.iter().zip(&row.values) {
        line.push(',');
        if v.is_finite() {
            line.push_str(&format!("{v}"));
            tbw.scalar(tag, row.step, v as f32)?;
        }
    }
    line.push('\n');
    f.write_all(line.as_bytes()).map_err(|e| Error::io(metrics.display().to_string(), e))?;
    tbw.flush()
}

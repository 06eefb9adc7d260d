//! `sylva train`: MuZero self-play on the RL env (a `VecEnv` stepped in parallel, one batched
//! search per step for all envs) feeding a bounded prioritised replay buffer, and the learner.
//! Self-play and learning alternate in one loop at a fixed ratio (`env_steps_per_update`), so a
//! seed and config give the same run on any thread count; logs go to TensorBoard event files,
//! `metrics.csv` and the resolved configs.

#![warn(missing_docs)]

pub mod bench;
pub mod checkpoint;
pub mod distributed;
pub mod export;
mod run_config;
mod selfplay;
pub mod tb;

pub use run_config::{DemoConfig, TrainConfig, load_config, task_config};
use selfplay::SelfPlay;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use sylva_agent::arch::{IoSpec, NetConfig};
use sylva_agent::learner::{Learner, LearnerConfig, Losses};
use sylva_agent::mcts::{Search, SearchConfig};
use sylva_agent::replay::{Game, Replay};
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::rl::{
    Agent, AnyEnv, AutoReset, Env, Recovering, Recovery, RecoveryConfig, StepAgent, StepPolicyKind,
    TaskConfig, TaskShared, VecEnv,
};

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

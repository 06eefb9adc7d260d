//! Training with self-play spread over processes or machines (the Python package's
//! `python -m sylva.ray train`): [`Actor`]s play games with the weights they were last sent, a
//! [`RemoteLearner`] takes their games into its replay buffer and trains. The two meet only
//! through bytes (weights one way, finished games the other), so the transport is the
//! caller's: Ray's object store, a queue, files.
//!
//! The learner keeps `sylva train`'s ratio of env steps to gradient steps
//! (`env_steps_per_update`) over the env steps the actors report; it writes the same run folder
//! (`config.toml`, `task.toml`, `metrics.csv`, TensorBoard events) and, at the end, an exported
//! policy. Unlike `sylva train`, such a run is not reproducible step for step (the games arrive
//! in the order the actors finish) and is not resumable (no checkpoints of the actors' envs).

use crate::{
    EpisodeStats, METRICS, Row, TrainConfig, io_of, make_row_of, task_config, tb, write_file, write_row,
};
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::time::Instant;
use sylva_agent::arch::IoSpec;
use sylva_agent::dense::SearchModel;
use sylva_agent::learner::{AgentModel, BurnEncoder, Learner, Losses};
use sylva_agent::net::MuZeroNet;
use sylva_agent::replay::{Replay, codec};
use sylva_env::error::{Error, Result};
use sylva_env::rl::TaskShared;

/// What an actor's `play` returns: the games that ended (encoded), their episode measures,
/// and how much it played.
#[derive(Clone, Debug, Default)]
pub struct Played {
    /// The finished games, `replay::codec::write_games`'s bytes.
    pub games: Vec<u8>,
    /// One entry per finished game.
    pub stats: Vec<EpisodeStats>,
    /// Env steps taken (all of the actor's envs).
    pub env_steps: u64,
    /// Search simulations run.
    pub sims: u64,
    /// Seconds spent searching.
    pub search_secs: f64,
}

/// A self-play actor: `cfg.envs` envs, their games in progress and the search (the self-play
/// half of `sylva train`, `[demo]` and `[recovery]` included), with the weights it was last
/// sent.
pub struct Actor {
    sp: crate::SelfPlay,
    cfg: TrainConfig,
    io: IoSpec,
    model: Option<AgentModel>,
    rng: ChaCha8Rng,
    learner_steps: u64,
}

impl Actor {
    /// Actor `index` of run config `cfg`: its envs play the episodes of the run seed
    /// `seeds::actor(cfg.seed, index)`.
    pub fn new(cfg: &TrainConfig, index: usize) -> Result<Actor> {
        sylva_agent::fp::flush_denormals();
        let (task, _) = task_config(cfg)?;
        let shared = TaskShared::new(task)?;
        let io = io_of(&shared)?;
        cfg.net.encoded(&io)?;
        let seed = sylva_env::seeds::actor(cfg.seed, index);
        let mine = TrainConfig { seed, ..cfg.clone() };
        let sp = crate::SelfPlay::new(shared, &mine, io)?;
        Ok(Actor { sp, cfg: mine, io, model: None, rng: ChaCha8Rng::seed_from_u64(seed), learner_steps: 0 })
    }

    /// Play with `weights` (a learner's `weights()`) from now on; `learner_steps` is the
    /// learner's step count, which sets the temperature and ends demonstrations.
    pub fn set_weights(&mut self, weights: &[u8], learner_steps: u64) -> Result<()> {
        let device = Device::flex();
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(weights.to_vec()))
            .map_err(|e| Error::input(format!("weights: {e}")))?;
        let net = MuZeroNet::new(&self.cfg.net, &self.io, &device, &mut ChaCha8Rng::seed_from_u64(0))?
            .try_load_record(record)
            .map_err(|e| Error::input(format!("weights: not this run's network ({e})")))?;
        let heads = net.heads(&self.cfg.net, self.io.actions);
        let shape = [self.cfg.net.input_planes(&self.io), self.io.height, self.io.width];
        self.model = Some(SearchModel { encoder: BurnEncoder { net, device, shape }, heads });
        self.learner_steps = learner_steps;
        Ok(())
    }

    /// Step every env `steps` times (one batched search a step); the games that ended on the way.
    pub fn play(&mut self, steps: usize) -> Result<Played> {
        let model = self
            .model
            .as_mut()
            .ok_or_else(|| Error::input("an actor plays once it has weights (set_weights)"))?;
        let (sims0, secs0) = (self.sp.sims, self.sp.search_secs);
        let temp = self.cfg.temperature_at(self.learner_steps);
        let (mut games, mut stats) = (Vec::new(), Vec::new());
        for _ in 0..steps {
            for (g, s) in self.sp.step(model, temp, &mut self.rng, self.learner_steps)? {
                games.push(g);
                stats.push(s);
            }
        }
        let mut bytes = Vec::new();
        codec::write_games(&mut bytes, &games).map_err(|e| Error::io("encoding games", e))?;
        Ok(Played {
            games: bytes,
            stats,
            env_steps: (steps * self.cfg.envs) as u64,
            sims: self.sp.sims - sims0,
            search_secs: self.sp.search_secs - secs0,
        })
    }
}

/// The learner of a run whose self-play happens in [`Actor`]s: the network, its optimiser and
/// the replay buffer, writing a run folder like `sylva train`'s.
pub struct RemoteLearner {
    cfg: TrainConfig,
    io: IoSpec,
    learner: Learner,
    replay: Replay,
    rng: ChaCha8Rng,
    env_steps: u64,
    trained_from: Option<u64>,
    window: Vec<Losses>,
    episodes: Vec<EpisodeStats>,
    sims: u64,
    search_secs: f64,
    root: PathBuf,
    /// `task.toml`'s text (the resolved task), which the exported policy carries.
    task_text: String,
    started: Instant,
    tbw: tb::EventWriter,
    metrics: std::fs::File,
    _lock: sylva_core::out::FolderLock,
}

impl RemoteLearner {
    /// A fresh run of `cfg` in the folder `out` (created; one learner or trainer at a time).
    pub fn new(cfg: &TrainConfig, out: &Path) -> Result<RemoteLearner> {
        let (task, task_label) = task_config(cfg)?;
        let io = io_of(&TaskShared::new(task.clone())?)?;
        cfg.net.encoded(&io)?;
        let learner = Learner::new(cfg.learner.clone(), cfg.net.clone(), io, cfg.seed)?;
        if std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some()) {
            return Err(Error::input(format!("{}: not empty (a run starts in a new folder)", out.display())));
        }
        std::fs::create_dir_all(out).map_err(|e| Error::user_io(out, e))?;
        let lock = sylva_core::out::FolderLock::acquire(out, "sylva train")?;
        let resolved = toml::to_string(cfg).map_err(|e| Error::input(format!("config: {e}")))?;
        write_file(&out.join("config.toml"), &resolved)?;
        let task_text = toml::to_string(&task).map_err(|e| Error::input(format!("{task_label}: {e}")))?;
        write_file(&out.join("task.toml"), &task_text)?;
        let metrics_path = out.join("metrics.csv");
        write_file(&metrics_path, &format!("step,env_steps,time_s,{}\n", METRICS.join(",")))?;
        let metrics = std::fs::OpenOptions::new()
            .append(true)
            .open(&metrics_path)
            .map_err(|e| Error::user_io(&metrics_path, e))?;
        Ok(RemoteLearner {
            cfg: cfg.clone(),
            io,
            replay: Replay::new(
                cfg.learner.replay_capacity,
                cfg.learner.priority_alpha,
                cfg.learner.priority_beta,
            ),
            learner,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            env_steps: 0,
            trained_from: None,
            window: Vec::new(),
            episodes: Vec::new(),
            sims: 0,
            search_secs: 0.0,
            tbw: tb::EventWriter::create(&out.join("tb"))?,
            metrics,
            root: out.to_path_buf(),
            task_text,
            started: Instant::now(),
            _lock: lock,
        })
    }

    /// The current weights, for `Actor::set_weights`.
    pub fn weights(&self) -> Result<Vec<u8>> {
        let bytes = self
            .learner
            .net
            .valid()
            .into_record()
            .into_bytes()
            .map_err(|e| Error::io("weights", std::io::Error::other(e.to_string())))?;
        Ok(bytes.to_vec())
    }

    /// Gradient steps taken.
    pub fn steps(&self) -> u64 {
        self.learner.steps
    }

    /// Env steps the actors reported.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Whether the run has taken its `learner_steps`.
    pub fn finished(&self) -> bool {
        self.learner.steps >= self.cfg.learner_steps
    }

    /// Take an actor's `play` results into the replay buffer.
    pub fn add(&mut self, played: &Played) -> Result<()> {
        let games =
            codec::read_games(&mut &played.games[..]).map_err(|e| Error::input(format!("games: {e}")))?;
        let frame_len = self.io.channels * self.io.height * self.io.width;
        for g in games {
            if g.frame_len != frame_len
                || g.actions_n != self.io.actions
                || g.frames_len() < g.len()
                || g.is_empty()
            {
                return Err(Error::input("games: not of this run's observations"));
            }
            self.replay.push(g, self.cfg.learner.td_steps, self.cfg.learner.discount);
        }
        self.episodes.extend_from_slice(&played.stats);
        self.env_steps += played.env_steps;
        self.sims += played.sims;
        self.search_secs += played.search_secs;
        if self.trained_from.is_none() && self.replay.positions() >= self.cfg.warmup_positions {
            self.trained_from = Some(self.env_steps);
        }
        Ok(())
    }

    /// Take the gradient steps now due (`env_steps_per_update` env steps each, once the buffer
    /// holds `warmup_positions`), logging a metrics row every `log_every`; returns how many.
    pub fn train_due(&mut self) -> Result<u64> {
        let Some(from) = self.trained_from else { return Ok(0) };
        let due = ((self.env_steps - from) as f64 / self.cfg.env_steps_per_update).floor() as u64 + 1;
        let before = self.learner.steps;
        let re = (self.cfg.learner.reanalyse_fraction > 0.0).then_some(&self.cfg.search);
        while self.learner.steps < due.min(self.cfg.learner_steps) {
            self.window.push(self.learner.train_step(&mut self.replay, re, &mut self.rng));
            if self.learner.steps.is_multiple_of(self.cfg.log_every) || self.finished() {
                let row = self.row();
                write_row(&mut self.tbw, &mut self.metrics, &self.root.join("metrics.csv"), &row)?;
                self.window.clear();
                self.episodes.clear();
            }
        }
        Ok(self.learner.steps - before)
    }

    fn row(&self) -> Row {
        let t = self.started.elapsed().as_secs_f64();
        make_row_of(
            self.learner.steps,
            self.env_steps,
            t,
            &self.window,
            &self.episodes,
            self.sims,
            self.search_secs,
        )
    }

    /// Write the current network as a policy folder (`sylva export`'s) to `out`.
    pub fn export(&self, out: &Path) -> Result<PathBuf> {
        let net = self.learner.net.valid();
        crate::export::write_policy(
            &self.cfg,
            self.task_text.clone(),
            (&self.cfg.net, self.io),
            &self.root,
            (self.learner.steps, self.env_steps, self.started.elapsed().as_secs_f64()),
            |p| {
                net.save_file(p)
                    .map_err(|e| Error::io(p.display().to_string(), std::io::Error::other(e.to_string())))
            },
            out,
        )
    }
}

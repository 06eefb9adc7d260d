//! `sylva eval task`: policies run in the RL env (SPEC §10) on the same episode seeds, the
//! map's quality Q measured against the ground truth after every step, and compared with
//! intervals (SPEC §11). [`TaskEval::evaluate`] gives an [`Evaluation`] in memory;
//! [`TaskEval::run`] also writes its folder (`episodes.csv`, `steps.csv`, `summary.csv`,
//! `comparisons.csv`, `curves.png`, `report.md`).
//!
//! A caller's own agent beside a baseline:
//!
//! ```no_run
//! use sylva_env::{error::Result, rl::{Agent, StepPolicyKind, Turn}};
//! use sylva_eval::task::{EvalPolicy, TaskEval};
//!
//! struct FirstMove;
//!
//! impl<const D: usize> Agent<D> for FirstMove {
//!     fn reset(&mut self, _turn: &Turn<'_, D>) -> Result<()> { Ok(()) }
//!     fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
//!         Ok((1..9).find(|&a| turn.info.action_mask[a]).unwrap_or(0))
//!     }
//! }
//!
//! fn main() -> Result<()> {
//!     let (task, label) = sylva_env::rl::load("quality-2d")?;
//!     let policies = vec![
//!         EvalPolicy::custom("first-move", |_seed| FirstMove)?,
//!         EvalPolicy::Step(StepPolicyKind::parse("closest-frontier")?),
//!     ];
//!     let result = TaskEval::new(task, &label, vec![1001, 1002], policies).run("out".as_ref(), |_, _| {})?;
//!     for c in result.comparisons.iter().filter(|c| c.measure == "qroi_auc") {
//!         println!("{} against {}: {}", c.policy, c.reference, c.text()); // +0.0123 [-0.0050, +0.0301], tied
//!     }
//!     Ok(()) // out/ holds episodes.csv, steps.csv, summary.csv, comparisons.csv, curves.png, report.md
//! }
//! ```

mod agents;
mod backends;
mod demo;
mod evaluation;
pub mod files;
mod measures;
mod merge;
mod options;
mod play;
mod report;

pub use agents::{CustomAgent, EvalPolicy, MakeAgent, MuZeroAgent, parse_policies};
pub use backends::{Disagreement, RuntimeBench, bench_runtime};
pub use demo::demo_section;
pub use evaluation::{Evaluation, HindsightBest, Setup, SummaryRow, hindsight_best};
pub use measures::{EpisodeRow, MEASURES, Measure, StallRule, coverage_auc, qroi_auc};
pub use merge::merge;
pub use options::{
    MAX_EPISODES_PER_SEED, MAX_RECORD, MAX_RECORD_STATES, MAX_SEEDS, MAX_SIMS, Spelling, TaskEvalOptions,
    parse_seeds, parse_steps,
};
pub use play::{Job, Plan, StepRec, Trace, run_any_episode, run_episode};
pub use report::markdown as report_markdown;
/// The recovery behaviour of `muzero+recovery:PATH` (its steps count in `decision_ms`).
pub use sylva_env::rl::Recovery;

use crate::compare::Bootstrap;
use std::path::Path;
use sylva_env::error::Result;
use sylva_env::rl::TaskConfig;

/// What to run.
#[derive(Clone)]
pub struct TaskEval {
    /// The evaluated task: its episodes, rewards and measures.
    pub cfg: TaskConfig,
    /// The file or preset the task came from, for messages and the report.
    pub label: String,
    /// Episode seeds (`--seeds`): episode e of seed s runs on the env seed `seeds::eval_episode(s, e)`.
    pub seeds: Vec<u64>,
    /// The policies, each run on every episode (their names must differ).
    pub policies: Vec<EvalPolicy>,
    /// Episodes per seed (`--episodes-per-seed`; 1 by default).
    pub episodes_per_seed: usize,
    /// When an episode counts as `stalled` (SPEC §10's rule by default).
    pub stall: StallRule,
    /// Episodes of each policy to record as GIFs in `record/` (`--record`; 0 by default).
    pub record: usize,
    /// Steps of each recorded episode whose state to record for `sylva plan`
    /// (`--record-states`; none by default).
    pub record_states: Vec<usize>,
    /// A policy every other is compared with, beside the best baseline (`--reference`).
    pub reference: Option<String>,
}

impl TaskEval {
    /// `policies` on one episode of each seed of `seeds` in task `cfg` (`label`: the file or
    /// preset it came from, for messages), with SPEC §10's stall rule.
    pub fn new(cfg: TaskConfig, label: &str, seeds: Vec<u64>, policies: Vec<EvalPolicy>) -> TaskEval {
        TaskEval {
            cfg,
            label: label.to_string(),
            seeds,
            policies,
            episodes_per_seed: 1,
            stall: StallRule::default(),
            record: 0,
            record_states: Vec::new(),
            reference: None,
        }
    }

    /// What the report states of this evaluation.
    pub fn setup(&self) -> Setup {
        Setup {
            cfg: self.cfg.clone(),
            label: self.label.clone(),
            seeds: self.seeds.clone(),
            episodes_per_seed: self.episodes_per_seed,
            stall: self.stall,
            reference: self.reference.clone(),
            bootstrap: Bootstrap::default(),
        }
    }

    /// Play every (policy, seed, episode) in parallel, `progress(done, total)` after each, and
    /// return the results (nothing is written; `record` is ignored).
    pub fn evaluate(&self, progress: impl Fn(usize, usize) + Sync) -> Result<Evaluation> {
        let plan = Plan::new(self.clone())?;
        let traces = plan.play_all(None, progress)?;
        plan.evaluation(traces)
    }

    /// `evaluate`, writing the evaluation's folder `out` (which must not exist, or be empty)
    /// and the recordings of `record` episodes per policy into `out/record`.
    pub fn run(&self, out: &Path, progress: impl Fn(usize, usize) + Sync) -> Result<Evaluation> {
        let plan = Plan::new(self.clone())?;
        let dir = sylva_env::io::OutDir::create(out, false)?;
        let record = dir.path("record");
        if self.record > 0 {
            std::fs::create_dir_all(&record)
                .map_err(|e| sylva_env::error::Error::io(format!("creating {}", record.display()), e))?;
        }
        let traces = plan.play_all((self.record > 0).then_some(record.as_path()), progress)?;
        let ev = plan.evaluation(traces)?;
        files::write(&ev, &dir)?;
        dir.commit()?;
        Ok(ev)
    }
}

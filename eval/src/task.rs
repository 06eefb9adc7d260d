//! `sylva eval --task`: policies run in the RL env (SPEC §10) on the same episode
//! seeds, the map's quality Q measured against the ground truth after every step. Writes
//! `episodes.csv`, `steps.csv`, `summary.csv`, `curves.png` and `report.md`.

use crate::nbv::{auc_by, value_at_by, x_grid};
use crate::plot::{self, Band};
use crate::record::{Recorder, file_stems};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use sylva_agent::policy::{Player, PolicySpec};
use sylva_env::error::Result;
use sylva_env::io::{OutDir, write_atomic};
/// The recovery behaviour of `muzero+recovery:PATH` (its steps count in `decision_ms`).
pub use sylva_env::task::Recovery;
use sylva_env::task::{
    Agent, Env, ExploreEnv, Recovering, ResetOptions, StepPolicyKind, TaskConfig, TaskShared, Turn,
    derive_seed, make_step_policy,
};

/// One step of an episode (step 0: after the first scan).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct StepRec {
    /// Steps taken (0: the state after the reset's first scan).
    pub step: usize,
    /// The action taken: 0 = stay, 1–8 a move to a neighbouring ground cell (SPEC §10); 0 at step 0.
    pub action: usize,
    /// The step's reward (SPEC §10); 0 at step 0.
    pub reward: f64,
    /// Discovered ratio after the step: the share of the region of interest's ground cells known, 0–1.
    pub discovered: f64,
    /// Q (eq 6.5) of the map against the ground truth after the step.
    pub q: f64,
    /// Q × observed / region cuboids (SPEC §10): the good map built so far.
    pub qroi: f64,
    /// Sum of the predicted-quality heatmap after the step (the agent's estimate; no ground truth).
    pub heatmap_total: f64,
    /// The step's move was refused as a collision: the robot did not move.
    pub collision: bool,
}

/// The columns of `episodes.csv` and `steps.csv` (what `merge` reads back).
const EPISODES_HEADER: &str = "policy,task,seed,episode,world,steps,return,coverage_auc,q_auc,steps_to_70,final_discovered,final_q,collisions,terminated,qroi_auc,final_qroi,stalled,decision_ms";
const STEPS_HEADER: &str = "policy,seed,episode,step,action,reward,discovered,q,heatmap_total,collision,qroi";

/// One episode's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRow {
    /// Policy name (`EvalPolicy::name`).
    pub policy: String,
    /// The `--seeds` seed the episode belongs to.
    pub seed: u64,
    /// Episode index within its seed; the env seed is `episode_seed(seed, episode)`.
    pub episode: usize,
    /// The episode's world: `<asset>-<placement seed, 16 hex digits>`.
    pub world: String,
    /// Steps taken before the episode ended (at most `max_steps`).
    pub steps: usize,
    /// The episode's return, the sum of its rewards (the `return` column).
    pub ret: f64,
    /// `coverage_auc` (SPEC §10): the discovered ratio summed over steps 1..=max_steps, / max_steps.
    pub coverage_auc: f64,
    /// `q_auc` (SPEC §10): the area under Q against the discovered ratio on [0, `stop_discovered`],
    /// divided by `stop_discovered`.
    pub q_auc: f64,
    /// First step at which the discovered ratio reached `stop_discovered` (0.7); `None`: none did.
    pub steps_to_70: Option<usize>,
    /// Discovered ratio at the episode's end.
    pub final_discovered: f64,
    /// Q at the episode's end.
    pub final_q: f64,
    /// `qroi_auc` (SPEC §10): qroi summed over steps 1..=max_steps, / max_steps.
    pub qroi_auc: f64,
    /// qroi at the episode's end (SPEC §10).
    pub final_qroi: f64,
    /// 50 consecutive steps with less than 0.005 of new ground (SPEC §10, `StallRule`).
    pub stalled: bool,
    /// Wall-clock milliseconds spent choosing actions, per step.
    pub decision_ms: f64,
    /// Steps whose move was refused as a collision.
    pub collisions: usize,
    /// The episode reached `stop_discovered` (false: it was truncated at `max_steps`).
    pub terminated: bool,
}

/// When an episode counts as `stalled` (SPEC §10): `window` consecutive steps, all inside the
/// episode, over which the discovered ratio grows by less than `min_gain`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StallRule {
    /// Steps in a window (SPEC §10: 50).
    pub window: usize,
    /// Growth of the discovered ratio below which a window stalls (SPEC §10: 0.005).
    pub min_gain: f64,
}

impl Default for StallRule {
    fn default() -> Self {
        StallRule { window: 50, min_gain: 0.005 }
    }
}

impl StallRule {
    /// Whether the episode's discovered ratio (one value per step, step 0 first) stalls.
    pub fn stalled(&self, discovered: &[f64]) -> bool {
        discovered.windows(self.window + 1).any(|w| w[self.window] - w[0] < self.min_gain)
    }
}

/// A policy `sylva eval --task` can run: a step policy (`random`, a goal policy through the
/// planner), an exported MuZero policy (`muzero:PATH`, searched with `sims` simulations or the
/// policy's own setting; `muzero+recovery:PATH` adds the `Recovery` behaviour), or any
/// [`Agent`] of the caller's ([`EvalPolicy::custom`]).
#[derive(Clone, Debug, PartialEq)]
pub enum EvalPolicy {
    /// `random` or a goal policy of `sylva eval`, driven through the planner.
    Step(StepPolicyKind),
    /// An exported policy: `muzero:PATH`, or `muzero+recovery:PATH` with a recovery.
    MuZero {
        /// The policy folder `sylva export` wrote (`policy.json`, `model.bpk`).
        path: PathBuf,
        /// Simulations per search (`--sims`); `None`: the policy's own setting.
        sims: Option<usize>,
        /// The recovery behaviour of `muzero+recovery:PATH`; `None` for `muzero:PATH`.
        recovery: Option<Recovery>,
    },
    /// A caller's agent (`EvalPolicy::custom`).
    Custom(CustomAgent),
}

/// Makes a caller's agent for each episode, given the episode's agent seed; implemented for
/// every `Fn(u64) -> A` whose `A` is an [`Agent`] in both dimensions.
pub trait MakeAgent: Send + Sync {
    /// The agent of one 2D episode, its random choices seeded by `seed`.
    fn make_2d(&self, seed: u64) -> Result<Box<dyn Agent<2>>>;
    /// The agent of one 3D episode, its random choices seeded by `seed`.
    fn make_3d(&self, seed: u64) -> Result<Box<dyn Agent<3>>>;
}

impl<F, A> MakeAgent for F
where
    F: Fn(u64) -> A + Send + Sync,
    A: Agent<2> + Agent<3> + 'static,
{
    fn make_2d(&self, seed: u64) -> Result<Box<dyn Agent<2>>> {
        Ok(Box::new(self(seed)))
    }
    fn make_3d(&self, seed: u64) -> Result<Box<dyn Agent<3>>> {
        Ok(Box::new(self(seed)))
    }
}

/// A caller's agent in an evaluation: its name (the `policy` column) and its maker.
#[derive(Clone)]
pub struct CustomAgent {
    name: String,
    make: Arc<dyn MakeAgent>,
}

impl std::fmt::Debug for CustomAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomAgent({})", self.name)
    }
}

impl PartialEq for CustomAgent {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name && Arc::ptr_eq(&self.make, &other.make)
    }
}

impl EvalPolicy {
    /// A caller's agent named `name` (a CSV field: no comma, quote or line break; not a built-in
    /// policy's name), one made by
    /// `make(seed)` for each episode.
    pub fn custom(name: &str, make: impl MakeAgent + 'static) -> Result<EvalPolicy> {
        if name.is_empty() || name.contains([',', '"', '\n', '\r']) {
            return Err(sylva_env::error::Error::input(format!(
                "agent name `{name}`: allowed a non-empty name without commas, quotes or line breaks"
            )));
        }
        // A built-in's name would make the reports take the agent for that policy.
        if StepPolicyKind::parse(name).is_ok()
            || name.starts_with("muzero:")
            || name.starts_with("muzero+recovery:")
        {
            return Err(sylva_env::error::Error::input(format!(
                "agent name `{name}`: a built-in policy's name (choose another)"
            )));
        }
        Ok(EvalPolicy::Custom(CustomAgent { name: name.to_string(), make: Arc::new(make) }))
    }

    /// The name in the CSVs' `policy` column: the step policy's name, `muzero:PATH`,
    /// `muzero+recovery:PATH` or the caller's name.
    pub fn name(&self) -> String {
        match self {
            EvalPolicy::Step(k) => k.name().to_string(),
            EvalPolicy::MuZero { path, recovery: None, .. } => format!("muzero:{}", path.display()),
            EvalPolicy::MuZero { path, recovery: Some(_), .. } => {
                format!("muzero+recovery:{}", path.display())
            }
            EvalPolicy::Custom(c) => c.name.clone(),
        }
    }

    /// The agent of one 2D episode, its random choices seeded by `seed`.
    pub fn agent_2d(&self, seed: u64) -> Result<Box<dyn Agent<2>>> {
        self.agent::<2>(seed)
    }

    /// The agent of one 3D episode, its random choices seeded by `seed`.
    pub fn agent_3d(&self, seed: u64) -> Result<Box<dyn Agent<3>>> {
        self.agent::<3>(seed)
    }

    /// The agent of one episode, its random choices seeded by `seed`.
    fn agent<const D: usize>(&self, seed: u64) -> Result<Box<dyn Agent<D>>>
    where
        EvalPolicy: AgentOf<D>,
    {
        match self {
            EvalPolicy::Step(k) => Ok(make_step_policy::<D>(*k, seed)),
            EvalPolicy::MuZero { path, sims, recovery } => {
                Ok(Box::new(MuZeroAgent::<D>::load(path, *sims, *recovery, seed)?))
            }
            EvalPolicy::Custom(c) => <EvalPolicy as AgentOf<D>>::custom(c, seed),
        }
    }
}

/// A caller's agent in dimension `D` (the evaluator's const-generic dispatch).
trait AgentOf<const D: usize> {
    fn custom(c: &CustomAgent, seed: u64) -> Result<Box<dyn Agent<D>>>;
}

impl AgentOf<2> for EvalPolicy {
    fn custom(c: &CustomAgent, seed: u64) -> Result<Box<dyn Agent<2>>> {
        c.make.make_2d(seed)
    }
}

impl AgentOf<3> for EvalPolicy {
    fn custom(c: &CustomAgent, seed: u64) -> Result<Box<dyn Agent<3>>> {
        c.make.make_3d(seed)
    }
}

/// An exported MuZero policy as an [`Agent`]: the last `frames` observations stacked as in
/// training, one search per step without noise; with a [`Recovery`], the planner's moves while
/// the robot's own discovered ratio stalls (they enter the policy's history as its own).
pub struct MuZeroAgent<const D: usize> {
    player: Player,
    rule: Option<Recovery>,
    seed: u64,
    recovery: Option<Recovering<D>>,
    /// The discovered ratio after each step of the episode (step 0 first).
    discovered: Vec<f64>,
}

impl<const D: usize> MuZeroAgent<D> {
    /// The policy folder `path` (`sims` overrides its simulations), the recovery's random
    /// choices seeded by `seed`.
    pub fn load(path: &Path, sims: Option<usize>, rule: Option<Recovery>, seed: u64) -> Result<Self> {
        Ok(MuZeroAgent {
            player: Player::load(path, sims)?,
            rule,
            seed,
            recovery: None,
            discovered: Vec::new(),
        })
    }
}

impl<const D: usize> Agent<D> for MuZeroAgent<D> {
    fn reset(&mut self, turn: &Turn<'_, D>) -> Result<()> {
        self.player.reset(turn.obs)?;
        self.recovery = self.rule.map(|rule| Recovering::new(rule, self.seed));
        self.discovered = vec![turn.info.discovered];
        Ok(())
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        if self.discovered.len() == turn.info.step {
            // A step since the last turn: its observation enters the history.
            self.player.observe(turn.obs);
            self.discovered.push(turn.info.discovered);
        }
        let mask = &turn.info.action_mask;
        let t = self.discovered.len() - 1;
        let discovered = &self.discovered;
        match self.recovery.as_mut().and_then(|r| r.active(t, |k| discovered[k])) {
            Some(f) => {
                let a = f.act(turn)?;
                self.player.follow(mask, a);
                Ok(a)
            }
            None => Ok(self.player.act(mask)),
        }
    }

    fn name(&self) -> String {
        "muzero".to_string()
    }
}

/// A comma-separated list of step policy names, `all` (every step policy, in its place) and
/// `muzero:PATH`s; each policy folder is checked now (one-line errors).
pub fn parse_policies(list: &str, sims: Option<usize>, recovery: Recovery) -> Result<Vec<EvalPolicy>> {
    let every: Vec<String> =
        StepPolicyKind::parse_list("all")?.into_iter().map(|k| k.name().to_string()).collect();
    let list: Vec<String> = list
        .split(',')
        .map(str::trim)
        .flat_map(|n| if n == "all" { every.clone() } else { vec![n.to_string()] })
        .collect();
    sylva_env::policy::parse_names(&list.join(","), |name| {
        let (path, recovery) = match (name.strip_prefix("muzero:"), name.strip_prefix("muzero+recovery:")) {
            (Some(p), _) => (p, None),
            (_, Some(p)) => (p, Some(recovery)),
            _ => {
                return StepPolicyKind::parse(name).map(EvalPolicy::Step).map_err(|e| {
                    sylva_env::error::Error::input(format!("{e}, muzero:PATH, muzero+recovery:PATH"))
                });
            }
        };
        let path = PathBuf::from(path);
        PolicySpec::read(&path)?;
        Ok(EvalPolicy::MuZero { path, sims, recovery })
    })
}

/// What to run.
#[derive(Clone)]
pub struct TaskEval {
    /// The evaluated task: its episodes, rewards and measures.
    pub cfg: TaskConfig,
    /// The file or preset the task came from, for messages and the report.
    pub label: String,
    /// Episode seeds (`--seeds`): episode e of seed s runs on the env seed `episode_seed(s, e)`.
    pub seeds: Vec<u64>,
    /// The policies, each run on every episode (their names must differ).
    pub policies: Vec<EvalPolicy>,
    /// Episodes per seed (`--episodes-per-seed`; 1 by default).
    pub episodes_per_seed: usize,
    /// When an episode counts as `stalled` (SPEC §10's rule by default).
    pub stall: StallRule,
    /// Episodes of each policy to record as GIFs in `record/` (`--record`; 0 by default).
    pub record: usize,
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
        }
    }
}

/// Mixed into an episode's seed to seed its agent's random choices.
const AGENT_SEED: u64 = 0x9071C7;

/// The seed of the random choices of the agent playing the episode of env seed `env_seed`
/// (the evaluator's rule, which the Python agents follow too).
pub fn agent_seed(env_seed: u64) -> u64 {
    env_seed ^ AGENT_SEED
}

/// The seed of episode `e` of seed `s`: `s` itself for the first.
pub fn episode_seed(s: u64, e: usize) -> u64 {
    if e == 0 { s } else { derive_seed(s, 0, e as u64) }
}

/// `coverage_auc` (SPEC §10): the discovered ratio summed over the steps 1..=max_steps, an
/// episode that ended early keeping its final value, divided by max_steps.
pub fn coverage_auc(recs: &[StepRec], max_steps: usize) -> f64 {
    time_auc(recs, max_steps, |r| r.discovered)
}

/// `qroi_auc` (SPEC §10): qroi summed over the steps 1..=max_steps the same way.
pub fn qroi_auc(recs: &[StepRec], max_steps: usize) -> f64 {
    time_auc(recs, max_steps, |r| r.qroi)
}

/// A per-step value summed over the steps 1..=max_steps, an episode that ended early keeping
/// its final value, divided by max_steps.
fn time_auc(recs: &[StepRec], max_steps: usize, v: impl Fn(&StepRec) -> f64) -> f64 {
    let last = recs.last().map_or(0.0, &v);
    (1..=max_steps).map(|t| recs.get(t).map_or(last, &v)).sum::<f64>() / max_steps.max(1) as f64
}

/// Play one episode of seed `seed` with `agent` (reset first), the map's Q measured against
/// the ground truth after every step.
pub fn run_episode<const D: usize>(
    shared: &Arc<TaskShared>,
    agent: &mut dyn Agent<D>,
    seed: u64,
) -> Result<Episode> {
    play(shared, agent, seed, None)
}

/// `run_episode`, drawing the kept steps into `record` when given (`--record`).
fn play<const D: usize>(
    shared: &Arc<TaskShared>,
    agent: &mut dyn Agent<D>,
    seed: u64,
    mut record: Option<&mut Recorder>,
) -> Result<Episode> {
    let cfg = &shared.cfg;
    let mut env = ExploreEnv::<D>::new(shared.clone())?;
    let mut obs = vec![0.0f32; env.observation_space().len()];
    let info = env.reset_into(Some(seed), &ResetOptions::default(), &mut obs)?;
    let world = format!("{}-{:016x}", cfg.worlds[info.asset], info.world_seed);
    agent.reset(&env.turn(&obs).expect("reset"))?;
    let (gt, mut tracker) = env.q_tracker().expect("reset");
    let mut q_now = |env: &ExploreEnv<D>| {
        let e = env.episode().expect("reset");
        tracker.update(e.map(), e.stats(), &gt)
    };
    let q0 = q_now(&env);
    let mut recs = vec![StepRec {
        step: 0,
        action: 0,
        reward: 0.0,
        discovered: info.discovered,
        q: q0.q,
        qroi: q0.qroi,
        heatmap_total: info.heatmap_total,
        collision: false,
    }];
    if let Some(r) = record.as_deref_mut() {
        r.frame(&recs[0], false, || env.render())?;
    }
    let mut decision = std::time::Duration::ZERO;
    loop {
        let t0 = std::time::Instant::now();
        let a = agent.act(&env.turn(&obs).expect("reset"))?;
        decision += t0.elapsed();
        let t = env.step_into(a, &mut obs).map_err(|e| {
            sylva_env::error::Error::input(format!(
                "agent `{}` at step {}: {e}",
                agent.name(),
                recs.len() - 1
            ))
        })?;
        let q = q_now(&env);
        recs.push(StepRec {
            step: t.info.step,
            action: a,
            reward: t.reward,
            discovered: t.info.discovered,
            q: q.q,
            qroi: q.qroi,
            heatmap_total: t.info.heatmap_total,
            collision: t.info.collision,
        });
        if let Some(r) = record.as_deref_mut() {
            r.frame(recs.last().unwrap(), t.terminated || t.truncated, || env.render())?;
            if t.terminated || t.truncated {
                r.end(env.episode().expect("reset"), &gt, &shared.predictor);
            }
        }
        if t.terminated || t.truncated {
            let decision_ms = 1e3 * decision.as_secs_f64() / t.info.step.max(1) as f64;
            return Ok(Episode { recs, world, terminated: t.terminated, decision_ms });
        }
    }
}

/// One episode as `run_episode` recorded it.
pub struct Episode {
    /// One record per step, step 0 (after the reset) first.
    pub recs: Vec<StepRec>,
    /// The episode's world: `<asset>-<placement seed, 16 hex digits>`.
    pub world: String,
    /// The episode reached `stop_discovered` (false: it was truncated at `max_steps`).
    pub terminated: bool,
    /// Wall-clock milliseconds the agent spent choosing its actions, per step.
    pub decision_ms: f64,
}

/// Run every (policy, seed, episode) in parallel; `progress(done, total)` after each. Writes
/// `episodes.csv`, `steps.csv`, `summary.csv`, `curves.png` and `report.md` into `out` (which
/// must not exist, or be empty) and returns its path.
///
/// A caller's own agent beside a baseline:
///
/// ```no_run
/// use sylva_env::{error::Result, task::{Agent, StepPolicyKind, Turn}};
/// use sylva_eval::task::{EvalPolicy, TaskEval};
///
/// struct FirstMove;
///
/// impl<const D: usize> Agent<D> for FirstMove {
///     fn reset(&mut self, _turn: &Turn<'_, D>) -> Result<()> { Ok(()) }
///     fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
///         Ok((1..9).find(|&a| turn.info.action_mask[a]).unwrap_or(0))
///     }
/// }
///
/// fn main() -> Result<()> {
///     let (task, label) = sylva_env::task::load("quality-2d")?;
///     let policies = vec![
///         EvalPolicy::custom("first-move", |_seed| FirstMove)?,
///         EvalPolicy::Step(StepPolicyKind::parse("closest-frontier")?),
///     ];
///     sylva_eval::task::run(&TaskEval::new(task, &label, vec![1001, 1002], policies), "out".as_ref(), |_, _| {})?;
///     Ok(()) // out/ holds episodes.csv, steps.csv, summary.csv, curves.png, report.md
/// }
/// ```
pub fn run(ev: &TaskEval, out: &Path, progress: impl Fn(usize, usize) + Sync) -> Result<PathBuf> {
    let plan = Plan::new(ev.clone())?;
    let dir = OutDir::create(out, false)?;
    if ev.record > 0 {
        std::fs::create_dir_all(dir.path("record")).map_err(|e| {
            sylva_env::error::Error::io(format!("creating {}", dir.path("record").display()), e)
        })?;
    }
    let jobs = plan.jobs();
    let stems = file_stems(&plan.names);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let per_policy = ev.seeds.len() * ev.episodes_per_seed;
    let results: Vec<Episode> = (0..jobs.len())
        .into_par_iter()
        .map(|j| {
            let (p, s, e) = jobs[j];
            // The first `record` episodes of each policy (jobs are policy, seed, episode order).
            let k = j - p * per_policy;
            let mut rec = (k < ev.record).then(|| {
                Recorder::new(format!("{}   seed {s}, episode {e}", plan.names[p]), ev.cfg.max_steps)
            });
            let r = match (plan.play_recorded(j, rec.as_mut()), rec) {
                (Ok(ep), Some(rec)) => {
                    rec.save(&dir.path(&format!("record/{}-{s}-{e}", stems[p]))).map(|_| ep)
                }
                (r, _) => r,
            };
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, jobs.len());
            r
        })
        .collect::<Result<_>>()?;
    plan.write_into(results, dir)
}

/// An evaluation ready to play: its policies' names and task data, and its jobs (policy,
/// seed, episode) in the order of the output files. `run` plays every job in parallel; a
/// caller can instead play them anywhere (another process, another machine: an episode
/// depends only on its job) and `write` the results, which gives `run`'s files (every number
/// but the wall-clock `decision_ms`).
pub struct Plan {
    ev: TaskEval,
    jobs: Vec<(usize, u64, usize)>,
    /// The `policy` column of each policy.
    pub names: Vec<String>,
    shareds: Vec<Arc<TaskShared>>,
}

impl Plan {
    /// Check the policies (distinct names, readable policy folders) and load the task data.
    pub fn new(ev: TaskEval) -> Result<Plan> {
        let shared = TaskShared::new(ev.cfg.clone())?;
        let names: Vec<String> = ev.policies.iter().map(EvalPolicy::name).collect();
        if let Some(n) = names.iter().enumerate().find_map(|(i, n)| names[..i].contains(n).then_some(n)) {
            return Err(sylva_env::error::Error::input(format!("policy `{n}` is listed twice")));
        }
        // A learned policy sees the observation it was trained on (e.g. a time channel); the
        // episodes, the reward and every measure stay the evaluated task's.
        let shareds = ev
            .policies
            .iter()
            .map(|p| match p {
                EvalPolicy::MuZero { path, .. } => {
                    let spec = PolicySpec::read(path)?;
                    let label = format!("{} (task_config)", path.join("policy.json").display());
                    let own: TaskConfig = sylva_env::config::parse(&spec.task_config, &label)?;
                    if own.observation == ev.cfg.observation {
                        return Ok(shared.clone());
                    }
                    TaskShared::new(TaskConfig { observation: own.observation, ..ev.cfg.clone() })
                }
                EvalPolicy::Step(_) | EvalPolicy::Custom(_) => Ok(shared.clone()),
            })
            .collect::<Result<Vec<_>>>()?;
        let jobs = (0..ev.policies.len())
            .flat_map(|p| {
                ev.seeds.iter().flat_map(move |&s| (0..ev.episodes_per_seed).map(move |e| (p, s, e)))
            })
            .collect();
        Ok(Plan { ev, jobs, names, shareds })
    }

    /// The jobs: (policy index, seed, episode), policies outermost.
    pub fn jobs(&self) -> &[(usize, u64, usize)] {
        &self.jobs
    }

    /// Play job `j` of `jobs()`.
    pub fn play(&self, j: usize) -> Result<Episode> {
        self.play_recorded(j, None)
    }

    fn play_recorded(&self, j: usize, rec: Option<&mut Recorder>) -> Result<Episode> {
        let &(p, s, e) = self.jobs.get(j).ok_or_else(|| {
            sylva_env::error::Error::input(format!(
                "job {j}: allowed 0 ..= {}",
                self.jobs.len().saturating_sub(1)
            ))
        })?;
        let seed = episode_seed(s, e);
        let (policy, shared) = (&self.ev.policies[p], &self.shareds[p]);
        if self.ev.cfg.dims == 2 {
            policy.agent::<2>(agent_seed(seed)).and_then(|mut a| play::<2>(shared, &mut *a, seed, rec))
        } else {
            policy.agent::<3>(agent_seed(seed)).and_then(|mut a| play::<3>(shared, &mut *a, seed, rec))
        }
    }

    /// Write the output files into `out` from `results`, the episode of every job in `jobs()`
    /// order.
    pub fn write(&self, results: Vec<Episode>, out: &Path) -> Result<PathBuf> {
        let n = self.jobs.len();
        if results.len() != n {
            return Err(sylva_env::error::Error::input(format!(
                "{} episodes for the evaluation's {n} jobs",
                results.len()
            )));
        }
        if let Some(j) = results.iter().position(|r| r.recs.is_empty()) {
            return Err(sylva_env::error::Error::input(format!("job {j}: an episode without steps")));
        }
        self.write_into(results, OutDir::create(out, false)?)
    }

    fn write_into(&self, results: Vec<Episode>, dir: OutDir) -> Result<PathBuf> {
        let (ev, names, jobs) = (&self.ev, &self.names, &self.jobs);
        let (stop, max_steps) = (ev.cfg.stop_discovered, ev.cfg.max_steps);
        let episodes: Vec<EpisodeRow> = jobs
            .iter()
            .zip(&results)
            .map(|(&(p, s, e), ep)| {
                let recs = &ep.recs;
                let last = recs.last().unwrap();
                EpisodeRow {
                    policy: names[p].clone(),
                    seed: s,
                    episode: e,
                    world: ep.world.clone(),
                    steps: last.step,
                    ret: recs.iter().map(|r| r.reward).sum(),
                    coverage_auc: coverage_auc(recs, max_steps),
                    q_auc: auc_by(recs, stop, |r| r.discovered, |r| r.q),
                    steps_to_70: recs.iter().find(|r| r.discovered >= stop).map(|r| r.step),
                    final_discovered: last.discovered,
                    final_q: last.q,
                    qroi_auc: qroi_auc(recs, max_steps),
                    final_qroi: last.qroi,
                    stalled: ev.stall.stalled(&recs.iter().map(|r| r.discovered).collect::<Vec<_>>()),
                    decision_ms: ep.decision_ms,
                    collisions: recs.iter().filter(|r| r.collision).count(),
                    terminated: ep.terminated,
                }
            })
            .collect();
        let recs: Vec<&[StepRec]> = results.iter().map(|r| &r.recs[..]).collect();
        write_outputs(ev, names, &episodes, jobs, &recs, dir)
    }
}

/// Write every output file of an evaluation: `episodes` (one row per job), the step records
/// `recs` of job (policy index into `names`, seed, episode) `jobs[i]`, and what follows from them.
fn write_outputs(
    ev: &TaskEval,
    names: &[String],
    episodes: &[EpisodeRow],
    jobs: &[(usize, u64, usize)],
    recs: &[&[StepRec]],
    dir: OutDir,
) -> Result<PathBuf> {
    let task = ev.cfg.preset_name();
    write_atomic(&dir.path("episodes.csv"), |w| {
        writeln!(w, "{EPISODES_HEADER}")?;
        for r in episodes {
            writeln!(
                w,
                "{},{task},{},{},{},{},{:.6},{:.6},{:.6},{},{:.6},{:.6},{},{},{:.6},{:.6},{},{:.4}",
                r.policy,
                r.seed,
                r.episode,
                r.world,
                r.steps,
                r.ret,
                r.coverage_auc,
                r.q_auc,
                r.steps_to_70.map_or(String::new(), |s| s.to_string()),
                r.final_discovered,
                r.final_q,
                r.collisions,
                r.terminated,
                r.qroi_auc,
                r.final_qroi,
                r.stalled as u8,
                r.decision_ms
            )?;
        }
        Ok(())
    })?;
    write_atomic(&dir.path("steps.csv"), |w| {
        writeln!(w, "{STEPS_HEADER}")?;
        for (&(p, s, e), ep) in jobs.iter().zip(recs) {
            for r in ep.iter() {
                writeln!(
                    w,
                    "{},{s},{e},{},{},{:.6},{:.6},{:.6},{:.4},{},{:.6}",
                    names[p],
                    r.step,
                    r.action,
                    r.reward,
                    r.discovered,
                    r.q,
                    r.heatmap_total,
                    r.collision,
                    r.qroi
                )?;
            }
        }
        Ok(())
    })?;
    let summary = summarize(names, episodes);
    write_atomic(&dir.path("summary.csv"), |w| {
        writeln!(
            w,
            "policy,task,episodes,return_mean,coverage_auc,q_auc,steps_to_70,qroi_auc,stalled_share,decision_ms"
        )?;
        for r in &summary {
            let s70 = r.steps_to_70.map_or(String::new(), |v| format!("{v:.2}"));
            writeln!(
                w,
                "{},{task},{},{:.6},{:.6},{:.6},{s70},{:.6},{:.4},{:.4}",
                r.policy,
                r.episodes,
                r.return_mean,
                r.coverage_auc,
                r.q_auc,
                r.qroi_auc,
                r.stalled_share,
                r.decision_ms
            )?;
        }
        Ok(())
    })?;
    curves(&dir.path("curves.png"), ev, names, jobs, recs)?;
    let mut report = report(ev, &summary);
    let baselines: Vec<&str> =
        names.iter().filter(|n| StepPolicyKind::parse(n).is_ok()).map(String::as_str).collect();
    if let Some(b) = hindsight_best(episodes, &baselines) {
        report += &format!(
            "\nPer-episode best of the {} step policies (in hindsight, the best of them in each episode \
             and measure, which no single policy can be): qroi_auc {:.4}, q_auc {:.4}, coverage_auc {:.4}.\n",
            baselines.len(),
            b.qroi_auc,
            b.q_auc,
            b.coverage_auc
        );
    }
    write_atomic(&dir.path("report.md"), |w| w.write_all(report.as_bytes()))?;
    dir.commit()
}

/// The mean over episodes of each measure's best value among `policies` in that episode: what
/// choosing the best of them for every episode in hindsight would score (a reference for how
/// far above the best single policy a measure can be). `None` with fewer than two policies or
/// no episode all of them played.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HindsightBest {
    /// Episodes that every one of the policies played: the means run over these.
    pub episodes: usize,
    /// Mean over those episodes of the best `qroi_auc` among the policies.
    pub qroi_auc: f64,
    /// Mean over those episodes of the best `q_auc` among the policies.
    pub q_auc: f64,
    /// Mean over those episodes of the best `coverage_auc` among the policies.
    pub coverage_auc: f64,
}

/// The per-episode best of `policies` in `episodes` (`HindsightBest`); `None` with fewer than two
/// policies or no episode that all of them played.
pub fn hindsight_best(episodes: &[EpisodeRow], policies: &[&str]) -> Option<HindsightBest> {
    if policies.len() < 2 {
        return None;
    }
    let mut by: std::collections::BTreeMap<(u64, usize), Vec<&EpisodeRow>> = Default::default();
    for r in episodes.iter().filter(|r| policies.contains(&r.policy.as_str())) {
        by.entry((r.seed, r.episode)).or_default().push(r);
    }
    let full: Vec<&Vec<&EpisodeRow>> = by.values().filter(|v| v.len() == policies.len()).collect();
    if full.is_empty() {
        return None;
    }
    let n = full.len() as f64;
    let best = |f: fn(&EpisodeRow) -> f64| {
        full.iter().map(|v| v.iter().map(|r| f(r)).fold(f64::NEG_INFINITY, f64::max)).sum::<f64>() / n
    };
    Some(HindsightBest {
        episodes: full.len(),
        qroi_auc: best(|r| r.qroi_auc),
        q_auc: best(|r| r.q_auc),
        coverage_auc: best(|r| r.coverage_auc),
    })
}

/// One line of an output CSV read back by `merge`, its errors prefixed by `at` (file: line).
struct Fields<'a, E: Fn() -> String> {
    cols: Vec<&'a str>,
    at: E,
}

impl<'a, E: Fn() -> String> Fields<'a, E> {
    fn new(line: &'a str, n: usize, at: E) -> Result<Self> {
        let f = Fields { cols: line.split(',').collect(), at };
        if f.cols.len() != n {
            return Err(f.bad(&format!("expected {n} columns")));
        }
        Ok(f)
    }

    fn bad(&self, what: &str) -> sylva_env::error::Error {
        sylva_env::error::Error::input(format!("{}{what}", (self.at)()))
    }

    fn text(&self, i: usize) -> &'a str {
        self.cols[i]
    }

    fn parse<T: std::str::FromStr>(&self, i: usize, what: &str) -> Result<T> {
        self.cols[i].parse().map_err(|_| self.bad(&format!("column {}: not {what}", i + 1)))
    }

    fn num(&self, i: usize) -> Result<f64> {
        self.parse(i, "a number")
    }

    fn count(&self, i: usize) -> Result<usize> {
        self.parse(i, "a count")
    }

    fn seed(&self, i: usize) -> Result<u64> {
        self.parse(i, "a seed")
    }

    fn flag(&self, i: usize) -> Result<bool> {
        match self.cols[i] {
            "true" | "1" => Ok(true),
            "false" | "0" => Ok(false),
            _ => Err(self.bad(&format!("column {}: not a flag", i + 1))),
        }
    }
}

/// `sylva eval --task TASK --merge DIR,DIR,… --out DIR`: one evaluation of the policies of
/// several earlier ones (e.g. a new policy beside baselines evaluated before), read back from
/// their `episodes.csv` and `steps.csv`, written as if run together. Each folder must be an
/// evaluation of `cfg`'s task, no policy may appear twice, and every policy must have the same
/// (seed, episode) set, so that all are measured on the same episodes.
pub fn merge(cfg: TaskConfig, label: String, dirs: &[PathBuf], out: &Path) -> Result<PathBuf> {
    use sylva_env::error::Error;
    let task = cfg.preset_name();
    let read = |d: &Path, f: &str, header: &str| -> Result<Vec<String>> {
        let path = d.join(f);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::input(format!(
                "--merge {}: cannot read {f}: {e} (give folders `sylva eval --task` wrote)",
                d.display()
            ))
        })?;
        let mut lines = text.lines().map(str::to_string);
        match lines.next() {
            Some(h) if h == header => Ok(lines.collect()),
            _ => Err(Error::input(format!("{}: the header is not `{header}`", path.display()))),
        }
    };
    let (mut names, mut episodes, mut jobs, mut recs) =
        (Vec::<String>::new(), Vec::new(), Vec::new(), Vec::new());
    for d in dirs {
        let at = |f: &str, k: usize| format!("{}: line {}: ", d.join(f).display(), k + 2);
        let bad = |f: &str, k: usize, what: &str| Error::input(format!("{}{what}", at(f, k)));
        let mut mine: Vec<String> = Vec::new();
        let mut index = std::collections::HashMap::new();
        for (k, line) in read(d, "episodes.csv", EPISODES_HEADER)?.iter().enumerate() {
            let c = Fields::new(line, 18, || at("episodes.csv", k))?;
            let bad = |what: &str| bad("episodes.csv", k, what);
            if c.text(1) != task {
                return Err(bad(&format!(
                    "task `{}`, not `{task}` (merge evaluations of one task)",
                    c.text(1)
                )));
            }
            let (f, u, b) = (|i| c.num(i), |i| c.count(i), |i| c.flag(i));
            let row = EpisodeRow {
                policy: c.text(0).to_string(),
                seed: c.seed(2)?,
                episode: u(3)?,
                world: c.text(4).to_string(),
                steps: u(5)?,
                ret: f(6)?,
                coverage_auc: f(7)?,
                q_auc: f(8)?,
                steps_to_70: if c.text(9).is_empty() { None } else { Some(u(9)?) },
                final_discovered: f(10)?,
                final_q: f(11)?,
                collisions: u(12)?,
                terminated: b(13)?,
                qroi_auc: f(14)?,
                final_qroi: f(15)?,
                stalled: b(16)?,
                decision_ms: f(17)?,
            };
            if !mine.contains(&row.policy) {
                if names.contains(&row.policy) {
                    return Err(bad(&format!("policy `{}` is in an earlier folder too", row.policy)));
                }
                mine.push(row.policy.clone());
            }
            let p = names.len() + mine.iter().position(|n| n == &row.policy).unwrap();
            if index.insert((row.policy.clone(), row.seed, row.episode), jobs.len()).is_some() {
                return Err(bad("this (policy, seed, episode) is listed twice"));
            }
            jobs.push((p, row.seed, row.episode));
            recs.push(Vec::new());
            episodes.push(row);
        }
        for (k, line) in read(d, "steps.csv", STEPS_HEADER)?.iter().enumerate() {
            let c = Fields::new(line, 11, || at("steps.csv", k))?;
            let (f, u) = (|i| c.num(i), |i| c.count(i));
            let seed = c.seed(1)?;
            let j = *index
                .get(&(c.text(0).to_string(), seed, u(2)?))
                .ok_or_else(|| bad("steps.csv", k, "an episode episodes.csv does not list"))?;
            recs[j].push(StepRec {
                step: u(3)?,
                action: u(4)?,
                reward: f(5)?,
                discovered: f(6)?,
                q: f(7)?,
                heatmap_total: f(8)?,
                collision: c.flag(9)?,
                qroi: f(10)?,
            });
        }
        if let Some(j) = (0..jobs.len()).find(|&j| recs[j].is_empty()) {
            let r = &episodes[j];
            return Err(Error::input(format!(
                "{}: no steps of {} seed {} episode {}",
                d.join("steps.csv").display(),
                r.policy,
                r.seed,
                r.episode
            )));
        }
        names.extend(mine);
    }
    if names.is_empty() {
        return Err(Error::input("--merge: the folders hold no episodes"));
    }
    let set = |p: usize| {
        let mut v: Vec<(u64, usize)> = jobs.iter().filter(|j| j.0 == p).map(|j| (j.1, j.2)).collect();
        v.sort_unstable();
        v
    };
    let first = set(0);
    if let Some(p) = (1..names.len()).find(|&p| set(p) != first) {
        return Err(Error::input(format!(
            "--merge: `{}` and `{}` were not evaluated on the same (seed, episode) set",
            names[0], names[p]
        )));
    }
    let mut seeds: Vec<u64> = Vec::new();
    for &(s, _) in &first {
        if !seeds.contains(&s) {
            seeds.push(s);
        }
    }
    let episodes_per_seed = first.len() / seeds.len();
    let dir = OutDir::create(out, false)?;
    let ev = TaskEval {
        cfg,
        label,
        seeds,
        policies: Vec::new(),
        episodes_per_seed,
        stall: StallRule::default(),
        record: 0,
    };
    let recs: Vec<&[StepRec]> = recs.iter().map(|r| &r[..]).collect();
    write_outputs(&ev, &names, &episodes, &jobs, &recs, dir)
}

/// One line of summary.csv.
pub struct SummaryRow {
    /// Policy name (`EvalPolicy::name`).
    pub policy: String,
    /// Episodes the policy played.
    pub episodes: usize,
    /// Mean return over the episodes.
    pub return_mean: f64,
    /// Mean `coverage_auc` over the episodes.
    pub coverage_auc: f64,
    /// Mean `q_auc` over the episodes.
    pub q_auc: f64,
    /// Mean over the episodes that reached the stop ratio.
    pub steps_to_70: Option<f64>,
    /// Episodes that reached `stop_discovered`.
    pub reached: usize,
    /// Mean `qroi_auc` over the episodes.
    pub qroi_auc: f64,
    /// Share of the episodes that stalled.
    pub stalled_share: f64,
    /// Mean over the episodes of their `decision_ms`, wall-clock milliseconds per step.
    pub decision_ms: f64,
}

fn summarize(names: &[String], episodes: &[EpisodeRow]) -> Vec<SummaryRow> {
    names
        .iter()
        .map(|p| {
            let mine: Vec<&EpisodeRow> = episodes.iter().filter(|r| &r.policy == p).collect();
            let n = mine.len().max(1) as f64;
            let reached: Vec<f64> = mine.iter().filter_map(|r| r.steps_to_70.map(|s| s as f64)).collect();
            SummaryRow {
                policy: p.clone(),
                episodes: mine.len(),
                return_mean: mine.iter().map(|r| r.ret).sum::<f64>() / n,
                coverage_auc: mine.iter().map(|r| r.coverage_auc).sum::<f64>() / n,
                q_auc: mine.iter().map(|r| r.q_auc).sum::<f64>() / n,
                steps_to_70: (!reached.is_empty())
                    .then(|| reached.iter().sum::<f64>() / reached.len() as f64),
                reached: reached.len(),
                qroi_auc: mine.iter().map(|r| r.qroi_auc).sum::<f64>() / n,
                stalled_share: mine.iter().filter(|r| r.stalled).count() as f64 / n,
                decision_ms: mine.iter().map(|r| r.decision_ms).sum::<f64>() / n,
            }
        })
        .collect()
}

fn curves(
    path: &Path,
    ev: &TaskEval,
    names: &[String],
    jobs: &[(usize, u64, usize)],
    results: &[&[StepRec]],
) -> Result<()> {
    let steps: Vec<f64> = (0..=ev.cfg.max_steps).map(|s| s as f64).collect();
    let xs = x_grid(ev.cfg.stop_discovered);
    let band = |label: &str, color, x: &[f64], at: Vec<Vec<f64>>| Band {
        label: label.to_string(),
        x: x.to_vec(),
        mid: at.iter().map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64).collect(),
        lo: at.iter().map(|v| v.iter().copied().fold(f64::INFINITY, f64::min)).collect(),
        hi: at.iter().map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)).collect(),
        color,
    };
    let (mut cov, mut qual, mut qroi) = (Vec::new(), Vec::new(), Vec::new());
    for (k, p) in names.iter().enumerate() {
        let runs: Vec<&[StepRec]> =
            jobs.iter().zip(results).filter(|(j, _)| j.0 == k).map(|(_, r)| *r).collect();
        let color = plot::PALETTE[k % plot::PALETTE.len()];
        let at_step = |v: fn(&StepRec) -> f64| -> Vec<Vec<f64>> {
            steps
                .iter()
                .map(|&t| runs.iter().map(|r| r.get(t as usize).map_or(v(r.last().unwrap()), v)).collect())
                .collect()
        };
        cov.push(band(p, color, &steps, at_step(|s| s.discovered)));
        qroi.push(band(p, color, &steps, at_step(|s| s.qroi)));
        let at_x: Vec<Vec<f64>> = xs
            .iter()
            .map(|&x| runs.iter().map(|r| value_at_by(r, x, |s| s.discovered, |s| s.q)).collect())
            .collect();
        qual.push(band(p, color, &xs, at_x));
    }
    plot::band_grid_sized(
        path,
        &format!("{}: {} episodes per policy", ev.cfg.preset_name(), ev.seeds.len() * ev.episodes_per_seed),
        1,
        3,
        (640, 460),
        &[
            ("discovered ratio against steps".into(), "step".into(), cov),
            ("qroi (good map built) against steps".into(), "step".into(), qroi),
            ("Q against discovered ground".into(), "discovered ratio".into(), qual),
        ],
    )
}

fn report(ev: &TaskEval, rows: &[SummaryRow]) -> String {
    let c = &ev.cfg;
    let mut s = format!(
        "# RL env evaluation: `{}`\n\nTask `{}` ({}), {}D, {} control, worlds {:?} ({}), lidar `{}`, noise {}; \
         max {} steps, terminated at {:.0} % discovered. Seeds {:?}, {} episode(s) per seed. `coverage_auc` \
         = the discovered ratio summed over steps 1..={} (an episode that ended keeps its last value) / {}; \
         `q_auc` = area under Q against the discovered ratio on [0, {}] / {}.\n\n",
        c.preset_name(),
        ev.label,
        c.task.name(),
        c.dims,
        match c.control {
            sylva_env::robot::Mode::Teleport => "teleport",
            sylva_env::robot::Mode::Husky => "husky",
        },
        c.worlds,
        c.sparsity,
        c.lidar,
        c.noise,
        c.max_steps,
        100.0 * c.stop_discovered,
        ev.seeds,
        ev.episodes_per_seed,
        c.max_steps,
        c.max_steps,
        c.stop_discovered,
        c.stop_discovered
    );
    s += &format!(
        "`qroi_auc` = qroi (Q × observed / region cuboids) summed over steps 1..={} the same way / {}; \
         `stalled` = an episode with {} consecutive steps gaining less than {} of discovered ratio; \
         `decision ms` = the policy's wall-clock time per step.\n\n",
        c.max_steps, c.max_steps, ev.stall.window, ev.stall.min_gain
    );
    s += "| policy | episodes | return | qroi_auc | q_auc | coverage_auc | stalled | decision ms | steps to 70 % (reached) |\n|---|---|---|---|---|---|---|---|---|\n";
    for r in rows {
        let g = r.steps_to_70.map_or("–".to_string(), |g| format!("{g:.1}"));
        s += &format!(
            "| {} | {} | {:.3} | {:.4} | {:.4} | {:.4} | {:.2} | {:.3} | {} ({}/{}) |\n",
            r.policy,
            r.episodes,
            r.return_mean,
            r.qroi_auc,
            r.q_auc,
            r.coverage_auc,
            r.stalled_share,
            r.decision_ms,
            g,
            r.reached,
            r.episodes
        );
    }
    s += "\n![curves](curves.png)\n";
    s
}

/// The demo's learned-versus-baseline section: for each task with a shipped policy under
/// `policies/<task>`, the policy beside `closest-frontier` (and `nbv-nobs` in 2D) on held-out
/// seeds (`seeds` in 2D, the first of them in 3D, whose episodes take longer; training never
/// uses them), each task's folder under `out`; markdown for the report.
pub fn demo_section(
    out: &Path,
    policies: &Path,
    seeds: &[u64],
    progress: impl Fn(usize, usize) + Sync,
) -> Result<String> {
    let mut md = String::from("## Learned policies against the baselines (RL env, `sylva eval --task`)\n\n");
    for task in ["coverage-2d", "quality-2d", "coverage-3d", "quality-3d"] {
        let pol = policies.join(task);
        if !pol.join("policy.json").is_file() {
            md += &format!(
                "- `{task}`: no shipped policy at `{}` (train and export one: README, `sylva train`).\n",
                pol.display()
            );
            continue;
        }
        let (cfg, label) = sylva_env::task::load(task)?;
        let mut policies = vec![
            EvalPolicy::MuZero { path: pol.clone(), sims: None, recovery: None },
            EvalPolicy::MuZero { path: pol.clone(), sims: None, recovery: Some(Recovery::default()) },
            EvalPolicy::Step(StepPolicyKind::parse("closest-frontier")?),
        ];
        let seeds = if cfg.dims == 2 {
            policies.push(EvalPolicy::Step(StepPolicyKind::parse("nbv-nobs")?));
            seeds
        } else {
            &seeds[..1.min(seeds.len())]
        };
        let ev = TaskEval {
            cfg,
            label,
            seeds: seeds.to_vec(),
            policies,
            episodes_per_seed: 1,
            stall: StallRule::default(),
            record: 1,
        };
        let baselines = match ev.policies.len() - 2 {
            1 => "one baseline".to_string(),
            n => format!("{n} baselines"),
        };
        let t = std::time::Instant::now();
        run(&ev, &out.join(task), &progress)?;
        let summary = std::fs::read_to_string(out.join(task).join("summary.csv"))
            .map_err(|e| sylva_env::error::Error::io(format!("reading {task} summary"), e))?;
        let sub = out.file_name().map_or("tasks".into(), |n| n.to_string_lossy().into_owned());
        md += &format!(
            "### `{task}`: `{}`, alone and with its recovery behaviour, beside {baselines}, seeds {:?} ({:.1} s)\n\n![curves]({sub}/{task}/curves.png)\n\n",
            pol.display(),
            seeds,
            t.elapsed().as_secs_f64(),
        );
        let mut lines = summary.lines();
        if let Some(h) = lines.next() {
            md += &format!("| {} |\n|{}\n", h.replace(',', " | "), "---|".repeat(h.split(',').count()));
        }
        for l in lines {
            md += &format!("| {} |\n", l.replace(',', " | "));
        }
        let names: Vec<String> = ev.policies.iter().map(EvalPolicy::name).collect();
        let stems = file_stems(&names);
        md += &format!(
            "\nThe same episode (seed {}) as each policy played it (`--record 1`):\n\n",
            ev.seeds[0]
        );
        md += &format!("| {} |\n|{}\n", names.join(" | "), "---|".repeat(names.len()));
        let gifs: Vec<String> = names
            .iter()
            .zip(&stems)
            .map(|(n, stem)| format!("![{n}]({sub}/{task}/record/{stem}-{}-0.gif)", ev.seeds[0]))
            .collect();
        md += &format!("| {} |\n\n", gifs.join(" | "));
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(step: usize, discovered: f64, qroi: f64) -> StepRec {
        StepRec {
            step,
            action: 1,
            reward: 0.0,
            discovered,
            q: 0.5,
            qroi,
            heatmap_total: 0.0,
            collision: false,
        }
    }

    #[test]
    fn qroi_auc_sums_the_steps_and_carries_an_early_end() {
        // Three steps of an episode of budget 5 that ended at step 3: steps 4 and 5 keep
        // step 3's value. (0.1 + 0.2 + 0.4 + 0.4 + 0.4) / 5 = 0.3; step 0 does not count.
        let recs: Vec<StepRec> =
            [0.05, 0.1, 0.2, 0.4].iter().enumerate().map(|(t, &q)| rec(t, 0.0, q)).collect();
        assert!((qroi_auc(&recs, 5) - 0.3).abs() < 1e-12);
        assert!((qroi_auc(&recs, 3) - 0.7 / 3.0).abs() < 1e-12);
        let recs: Vec<StepRec> =
            [0.0, 0.1, 0.3, 0.6].iter().enumerate().map(|(t, &d)| rec(t, d, 0.0)).collect();
        assert!((coverage_auc(&recs, 4) - 1.6 / 4.0).abs() < 1e-12);
    }

    #[test]
    fn merged_lines_name_the_file_line_and_column_of_a_bad_value() {
        let at = || "f.csv: line 3: ".to_string();
        let c = Fields::new("a,2.5,7,true,x", 5, at).unwrap();
        assert_eq!(
            (c.text(0), c.num(1).unwrap(), c.count(2).unwrap(), c.flag(3).unwrap()),
            ("a", 2.5, 7, true)
        );
        assert_eq!(c.seed(2).unwrap(), 7);
        assert_eq!(c.count(1).err().unwrap().to_string(), "f.csv: line 3: column 2: not a count");
        assert_eq!(c.flag(4).err().unwrap().to_string(), "f.csv: line 3: column 5: not a flag");
        let e = Fields::new("a,b", 5, at).err().unwrap().to_string();
        assert_eq!(e, "f.csv: line 3: expected 5 columns");
    }

    #[test]
    fn stalled_needs_a_whole_window_inside_the_episode() {
        let rule = StallRule { window: 3, min_gain: 0.005 };
        // 0.01 a step: never stalled.
        let steady: Vec<f64> = (0..10).map(|t| 0.01 * t as f64).collect();
        assert!(!rule.stalled(&steady));
        // Steps 4..7 gain 0.004 in all (< 0.005 over 3 steps): stalled.
        let mut flat = steady.clone();
        for (k, v) in flat.iter_mut().enumerate().skip(5) {
            *v = 0.04 + 0.001 * (k as f64 - 4.0).min(3.0) + if k >= 8 { 0.05 } else { 0.0 };
        }
        assert!(rule.stalled(&flat), "{flat:?}");
        // A flat stretch of only 2 steps at the end is not a whole window.
        let short = [0.0, 0.1, 0.2, 0.3, 0.3, 0.3];
        assert!(!rule.stalled(&short));
        let long = [0.0, 0.1, 0.2, 0.3, 0.3, 0.3, 0.3];
        assert!(rule.stalled(&long));
        // Exactly min_gain over the window is progress.
        assert!(!rule.stalled(&[0.0, 0.0, 0.0, 0.005]));
        assert!(!StallRule::default().stalled(&vec![0.0; 50]), "50 values are only 49 steps");
        assert!(StallRule::default().stalled(&vec![0.0; 51]));
    }

    #[test]
    fn hindsight_best_takes_each_episodes_best_per_measure() {
        let row = |policy: &str, seed, qroi_auc, q_auc, coverage_auc| EpisodeRow {
            policy: policy.into(),
            seed,
            episode: 0,
            world: String::new(),
            steps: 1,
            ret: 0.0,
            coverage_auc,
            q_auc,
            steps_to_70: None,
            final_discovered: 0.0,
            final_q: 0.0,
            qroi_auc,
            final_qroi: 0.0,
            stalled: false,
            decision_ms: 0.0,
            collisions: 0,
            terminated: false,
        };
        let rows = [
            row("a", 1, 0.30, 0.50, 0.60),
            row("b", 1, 0.20, 0.55, 0.70),
            row("a", 2, 0.10, 0.40, 0.50),
            row("b", 2, 0.40, 0.45, 0.40),
            row("c", 2, 0.90, 0.90, 0.90), // not asked for
            row("a", 3, 0.50, 0.50, 0.50), // b did not play seed 3
        ];
        let b = hindsight_best(&rows, &["a", "b"]).unwrap();
        assert_eq!(b.episodes, 2);
        assert!((b.qroi_auc - (0.30 + 0.40) / 2.0).abs() < 1e-12);
        assert!((b.q_auc - (0.55 + 0.45) / 2.0).abs() < 1e-12);
        assert!((b.coverage_auc - (0.70 + 0.50) / 2.0).abs() < 1e-12);
        assert_eq!(hindsight_best(&rows, &["a"]), None);
    }

    #[test]
    fn all_expands_in_its_place_in_a_policy_list() {
        let names = |list: &str| -> Vec<String> {
            parse_policies(list, None, Recovery::default()).unwrap().iter().map(EvalPolicy::name).collect()
        };
        let every = names("all");
        assert_eq!(every.len(), 9, "{every:?}");
        assert_eq!(every.last().map(String::as_str), Some("random"));
        let mixed = names("random,all");
        assert_eq!(mixed[0], "random");
        assert_eq!(mixed.len(), 9, "no policy twice: {mixed:?}");
        assert_eq!(names("closest-frontier"), ["closest-frontier"]);
    }

    #[test]
    fn a_custom_agent_is_named_like_no_built_in_and_fits_a_csv_field() {
        let make = |seed: u64| make_step_policy::<2>(StepPolicyKind::Random, seed);
        struct Wrap(Box<dyn Agent<2>>);
        impl Agent<2> for Wrap {
            fn reset(&mut self, t: &Turn<'_, 2>) -> Result<()> {
                self.0.reset(t)
            }
            fn act(&mut self, t: &Turn<'_, 2>) -> Result<usize> {
                self.0.act(t)
            }
        }
        impl Agent<3> for Wrap {
            fn reset(&mut self, _: &Turn<'_, 3>) -> Result<()> {
                Ok(())
            }
            fn act(&mut self, _: &Turn<'_, 3>) -> Result<usize> {
                Ok(0)
            }
        }
        let ok = EvalPolicy::custom("mine", move |s| Wrap(make(s))).unwrap();
        assert_eq!(ok.name(), "mine");
        for bad in ["", "a,b", "closest-frontier", "random", "muzero:x", "muzero+recovery:x"] {
            let e = EvalPolicy::custom(bad, move |s| Wrap(make(s))).unwrap_err().to_string();
            assert!(e.contains("agent name"), "{bad}: {e}");
        }
    }
}

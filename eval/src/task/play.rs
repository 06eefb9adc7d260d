//! Playing an evaluation's episodes: one episode of one agent with Q measured after every step
//! (`play`), and an evaluation's jobs (`Plan`), played here in parallel or anywhere else.

use super::evaluation::Evaluation;
use super::{EvalPolicy, TaskEval};
use crate::record::{Recorder, file_stems};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use sylva_env::error::{Error, Result};
use sylva_env::rl::{Agent, AnyAgent, Env, ExploreEnv, ResetOptions, TaskConfig, TaskShared};
use sylva_env::seeds;

/// One step of an episode (step 0: after the first scan).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    /// qroi's U_occ part: the observed occupied cuboids' COV over the region's U_occ cuboids.
    pub qocc: f64,
    /// qroi's U_empty part: the observed empty cuboids' 1 − L1/N over the region's U_empty cuboids.
    pub qempty: f64,
    /// Sum of the predicted-quality heatmap after the step (the agent's estimate; no ground truth).
    pub heatmap_total: f64,
    /// The step's move was refused as a collision: the robot did not move.
    pub collision: bool,
}

/// One played episode: what `play` recorded (serialized: what crosses between Ray's processes).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// One record per step, step 0 (after the reset) first.
    pub recs: Vec<StepRec>,
    /// The episode's world: `<asset>-<placement seed, 16 hex digits>`.
    pub world: String,
    /// The episode reached `stop_discovered` (false: it was truncated at `max_steps`).
    pub terminated: bool,
    /// Wall-clock milliseconds the agent spent choosing its actions, per step.
    pub decision_ms: f64,
}

/// One job of an evaluation: a policy's episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Job {
    /// Index of the policy in the evaluation's list.
    pub policy: usize,
    /// The `--seeds` seed.
    pub seed: u64,
    /// The episode of that seed.
    pub episode: usize,
}

impl Job {
    /// The episode's env seed (`seeds::eval_episode`).
    pub fn env_seed(&self) -> u64 {
        seeds::eval_episode(self.seed, self.episode)
    }
}

/// Play one episode of env seed `seed` with `agent` (reset first), the map's Q measured against
/// the ground truth after every step.
pub fn run_episode<const D: usize>(
    shared: &Arc<TaskShared>,
    agent: &mut dyn Agent<D>,
    seed: u64,
) -> Result<Trace> {
    play(shared, agent, seed, None)
}

/// `run_episode` for an agent of either dimension (the task's).
pub fn run_any_episode(
    shared: &Arc<TaskShared>,
    agent: AnyAgent,
    seed: u64,
    record: Option<&mut Recorder>,
) -> Result<Trace> {
    match agent {
        AnyAgent::D2(mut a) => play::<2>(shared, &mut *a, seed, record),
        AnyAgent::D3(mut a) => play::<3>(shared, &mut *a, seed, record),
    }
}

/// `run_episode`, drawing the kept steps into `record` when given (`--record`).
fn play<const D: usize>(
    shared: &Arc<TaskShared>,
    agent: &mut dyn Agent<D>,
    seed: u64,
    mut record: Option<&mut Recorder>,
) -> Result<Trace> {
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
        qocc: q0.qocc,
        qempty: q0.qempty,
        heatmap_total: info.heatmap_total,
        collision: false,
    }];
    if let Some(r) = record.as_deref_mut() {
        r.frame(&recs[0], false, || env.render())?;
    }
    let mut decision = std::time::Duration::ZERO;
    // With `--record-states`: the last observations and the actions after them.
    let keep_history = record.as_deref().is_some_and(|r| !r.state_steps.is_empty());
    let mut history: std::collections::VecDeque<(Vec<f32>, usize)> = Default::default();
    loop {
        let step = recs.len() - 1;
        if let Some(r) = record.as_deref_mut().filter(|r| r.state_steps.contains(&step)) {
            let e = env.episode().expect("reset");
            let task = toml::to_string(cfg).map_err(|e| Error::input(format!("the task's TOML: {e}")))?;
            let shape = vec![cfg.channels(), e.view().spec.shape[0], e.view().spec.shape[1]];
            let h: Vec<(Vec<f32>, usize)> = history.iter().cloned().collect();
            let state = crate::states::Captured::new(e, &agent.name(), seed, task, cfg.map.cuboid, &h, shape);
            r.states.push((state, e.map().spec.shape.to_vec()));
        }
        let t0 = std::time::Instant::now();
        let a = agent.act(&env.turn(&obs).expect("reset"))?;
        decision += t0.elapsed();
        if let Some((state, _)) =
            record.as_deref_mut().and_then(|r| r.states.last_mut()).filter(|s| s.0.step() == step)
        {
            state.took(a);
        }
        if keep_history {
            history.push_back((obs.clone(), a));
            if history.len() > crate::states::HISTORY {
                history.pop_front();
            }
        }
        let t = env
            .step_into(a, &mut obs)
            .map_err(|e| Error::input(format!("agent `{}` at step {}: {e}", agent.name(), recs.len() - 1)))?;
        let q = q_now(&env);
        recs.push(StepRec {
            step: t.info.step,
            action: a,
            reward: t.reward,
            discovered: t.info.discovered,
            q: q.q,
            qroi: q.qroi,
            qocc: q.qocc,
            qempty: q.qempty,
            heatmap_total: t.info.heatmap_total,
            collision: t.info.collision,
        });
        let end = t.terminated || t.truncated;
        if let Some(r) = record.as_deref_mut() {
            r.frame(recs.last().unwrap(), end, || env.render())?;
            if end {
                r.end(env.episode().expect("reset"), &gt, &shared.predictor);
            }
        }
        if end {
            let decision_ms = 1e3 * decision.as_secs_f64() / t.info.step.max(1) as f64;
            return Ok(Trace { recs, world, terminated: t.terminated, decision_ms });
        }
    }
}

/// An evaluation ready to play: its policies' names and task data, and its jobs in the order
/// of the output files (policies outermost, then seeds, then episodes). [`TaskEval::run`]
/// plays every job in parallel; a caller can instead play them anywhere (another process,
/// another machine: an episode depends only on its job) and make the [`Evaluation`] of the
/// traces, which gives `run`'s files (every number but the wall-clock `decision_ms`).
pub struct Plan {
    ev: TaskEval,
    jobs: Vec<Job>,
    /// The `policy` column of each policy.
    pub names: Vec<String>,
    shareds: Vec<Arc<TaskShared>>,
}

impl Plan {
    /// Check the policies (distinct names, readable policy folders, the reference among them)
    /// and load the task data.
    pub fn new(ev: TaskEval) -> Result<Plan> {
        let shared = TaskShared::new(ev.cfg.clone())?;
        let names: Vec<String> = ev.policies.iter().map(EvalPolicy::name).collect();
        if let Some(n) = names.iter().enumerate().find_map(|(i, n)| names[..i].contains(n).then_some(n)) {
            return Err(Error::input(format!("policy `{n}` is listed twice")));
        }
        super::evaluation::check_reference(ev.reference.as_deref(), &names)?;
        // A learned policy sees the observation it was trained on (e.g. a time channel); the
        // episodes, the reward and every measure stay the evaluated task's.
        let shareds = ev
            .policies
            .iter()
            .map(|p| match p.own_observation()? {
                Some(own) if own != ev.cfg.observation => {
                    TaskShared::new(TaskConfig { observation: own, ..ev.cfg.clone() })
                }
                _ => Ok(shared.clone()),
            })
            .collect::<Result<Vec<_>>>()?;
        let jobs = (0..ev.policies.len())
            .flat_map(|policy| {
                ev.seeds.iter().flat_map(move |&seed| {
                    (0..ev.episodes_per_seed).map(move |episode| Job { policy, seed, episode })
                })
            })
            .collect();
        Ok(Plan { ev, jobs, names, shareds })
    }

    /// The jobs, policies outermost.
    pub fn jobs(&self) -> &[Job] {
        &self.jobs
    }

    /// Play job `j` of `jobs()`.
    pub fn play(&self, j: usize) -> Result<Trace> {
        self.play_recorded(j, None)
    }

    fn play_recorded(&self, j: usize, rec: Option<&mut Recorder>) -> Result<Trace> {
        let job = *self.jobs.get(j).ok_or_else(|| {
            Error::input(format!("job {j}: allowed 0 ..= {}", self.jobs.len().saturating_sub(1)))
        })?;
        let seed = job.env_seed();
        let agent = self.ev.policies[job.policy].agent(self.ev.cfg.dims, seeds::eval_agent(seed))?;
        run_any_episode(&self.shareds[job.policy], agent, seed, rec)
    }

    /// Play every job in parallel; `progress(done, total)` after each. With `record`, the
    /// first `ev.record` episodes of each policy are recorded into that folder.
    pub(crate) fn play_all(
        &self,
        record: Option<&Path>,
        progress: impl Fn(usize, usize) + Sync,
    ) -> Result<Vec<Trace>> {
        let stems = file_stems(&self.names);
        let done = AtomicUsize::new(0);
        let per_policy = self.ev.seeds.len() * self.ev.episodes_per_seed;
        crate::rounds::try_map(self.jobs.len(), |j| {
            let job = self.jobs[j];
            // The first `record` episodes of each policy (jobs are in policy, seed, episode order).
            let k = j - job.policy * per_policy;
            let mut rec = record.filter(|_| k < self.ev.record).map(|_| {
                Recorder::new(
                    format!("{}   seed {}, episode {}", self.names[job.policy], job.seed, job.episode),
                    self.ev.cfg.max_steps,
                )
                .with_states(&self.ev.record_states)
            });
            let r = match (self.play_recorded(j, rec.as_mut()), rec, record) {
                (Ok(trace), Some(rec), Some(dir)) => rec
                    .save(&dir.join(format!("{}-{}-{}", stems[job.policy], job.seed, job.episode)))
                    .map(|_| trace),
                (r, _, _) => r,
            };
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, self.jobs.len());
            r
        })
    }

    /// The evaluation of `traces`, the episode of every job in `jobs()` order.
    pub fn evaluation(&self, traces: Vec<Trace>) -> Result<Evaluation> {
        let n = self.jobs.len();
        if traces.len() != n {
            return Err(Error::input(format!("{} episodes for the evaluation's {n} jobs", traces.len())));
        }
        if let Some(j) = traces.iter().position(|r| r.recs.is_empty()) {
            return Err(Error::input(format!("job {j}: an episode without steps")));
        }
        let (cfg, task) = (&self.ev.cfg, self.ev.cfg.preset_name());
        let episodes = self
            .jobs
            .iter()
            .zip(&traces)
            .map(|(job, t)| {
                super::EpisodeRow::measure(
                    &self.names[job.policy],
                    &task,
                    job.seed,
                    job.episode,
                    t,
                    cfg.max_steps,
                    &self.ev.stall,
                )
            })
            .collect();
        let steps = traces.into_iter().map(|t| t.recs).collect();
        Evaluation::new(self.ev.setup(), self.names.clone(), episodes, steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    thread_local!(static DEPTH: Cell<usize> = const { Cell::new(0) });
    static DEEPEST: AtomicUsize = AtomicUsize::new(0);

    /// An agent that counts how many episodes are in progress on its thread's stack (made at
    /// an episode's start, dropped at its end).
    struct Probe;

    impl Probe {
        fn new() -> Probe {
            let d = DEPTH.with(|c| {
                c.set(c.get() + 1);
                c.get()
            });
            DEEPEST.fetch_max(d, Ordering::SeqCst);
            Probe
        }
    }

    impl Drop for Probe {
        fn drop(&mut self) {
            DEPTH.with(|c| c.set(c.get() - 1));
        }
    }

    impl<const D: usize> Agent<D> for Probe {
        fn reset(&mut self, _: &sylva_env::rl::Turn<'_, D>) -> Result<()> {
            Ok(())
        }
        fn act(&mut self, turn: &sylva_env::rl::Turn<'_, D>) -> Result<usize> {
            Ok((1..9).find(|&a| turn.info.action_mask[a]).unwrap_or(0))
        }
    }

    #[test]
    fn episodes_do_not_nest_on_a_waiting_thread() {
        // A worker waiting inside an episode must not start further episodes on its own stack
        // (thousands of them overflowed it).
        let (mut cfg, label) = sylva_env::rl::load("coverage-2d").unwrap();
        cfg.max_steps = 2;
        // Each agent, once made, waits until every pool thread has run a closure (as loading a
        // policy once set every thread's float mode): a worker waiting there runs queued tasks.
        let probe = EvalPolicy::custom("probe", |_| {
            let p = Probe::new();
            rayon::broadcast(|_| ());
            p
        })
        .unwrap();
        let ev = TaskEval::new(cfg, &label, (1..=64).collect(), vec![probe]);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let n = pool.install(|| ev.evaluate(|_, _| {})).unwrap().episodes.len();
        assert_eq!(n, 64);
        let d = DEEPEST.load(Ordering::SeqCst);
        assert!(d <= 2, "{d} episodes in progress on one thread");
    }
}

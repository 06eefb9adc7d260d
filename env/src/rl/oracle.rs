//! Evaluation-only oracles (SPEC §11): agents that read the ground truth to learn the true
//! gain of qroi that a move or a view brings, by playing it on a copy of the episode. They
//! bound what a policy could reach from the same state with one move (or one view) of
//! lookahead. No agent of a user's can be one (a [`Turn`] holds no ground truth), and the
//! evaluation never counts them as baselines.

use super::agent::{Agent, Turn};
use super::env::{Episode, ExploreEnv};
use super::step_policy::{Moves, StepAgent};
use super::{Env, N_ACTIONS, StepPolicyKind};
use crate::error::{Error, Result, check_range};
use crate::explore::PlanningState;
use crate::goal::{PolicyKind, nbv};
use crate::grid::Grid;
use crate::quality::QTracker;
use crate::sim::Sim;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// An oracle by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum OracleKind {
    /// `oracle-1`: each step, the allowed action whose step raises the true qroi most.
    OneStep,
    /// `oracle-nbv`: NBV's candidate views (SPEC §9), each scored by the true gain of qroi a
    /// scan there brings per step of the path to it; the best one's path is followed.
    Nbv,
}

impl OracleKind {
    /// Every oracle, in report order.
    pub const ALL: [OracleKind; 2] = [OracleKind::OneStep, OracleKind::Nbv];

    /// The name in policy lists and reports: `oracle-1`, `oracle-nbv`.
    pub fn name(&self) -> &'static str {
        match self {
            OracleKind::OneStep => "oracle-1",
            OracleKind::Nbv => "oracle-nbv",
        }
    }

    /// The oracle named `s`, if one is.
    pub fn parse(s: &str) -> Option<OracleKind> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// The oracles' constants (`[oracle]` of a task).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleConfig {
    /// `oracle-nbv` scores at most this many of NBV's candidates, evenly spread over them in
    /// cell order (each costs a copy of the map and a scan).
    pub candidates: usize,
    /// Below this true gain of qroi (the best move's, or the best view's), the oracle has
    /// nothing left nearby to improve and walks to the closest frontier instead.
    pub min_gain: f64,
}

impl Default for OracleConfig {
    fn default() -> Self {
        OracleConfig { candidates: 32, min_gain: 1e-4 }
    }
}

impl crate::config::Validate for OracleConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "oracle.candidates", self.candidates, 1, 10_000)?;
        check_range(f, "oracle.min_gain", self.min_gain, 0.0, 1.0)
    }
}

/// The ground truth on the map grid (0/1 floats) and a Q tracker over the region of interest
/// of a simulation: what the evaluation measures qroi with.
pub(crate) fn truth_tracker<const D: usize>(sim: &Sim<D>, cuboid: usize) -> (Grid<f32, D>, QTracker<D>) {
    let g = sim.ground_truth();
    let gt = Grid { spec: g.spec, data: g.data.iter().map(|&v| v as f32).collect::<Vec<f32>>() };
    let res = crate::grid::decimal_f64(sim.cfg.map.res);
    let t = QTracker::<D>::new(
        sim.stats.spec.shape,
        cuboid,
        res,
        crate::quality::QualityConfig::default(),
        crate::roi::Roi::new(&sim.stats.spec).filter(),
    );
    (gt, t)
}

/// An oracle as an [`Agent`]; it reads the episode behind the turn (ground truth included).
pub struct Oracle<const D: usize> {
    kind: OracleKind,
    /// The episode's ground truth and the tracker of the qroi of the robot's own map.
    truth: Option<(Grid<f32, D>, QTracker<D>)>,
    /// `oracle-1`: one copy of the env per action (and its observation), kept between steps
    /// so that copying reuses their storage.
    envs: Vec<(ExploreEnv<D>, Vec<f32>)>,
    /// `oracle-nbv`: copies of the simulation, one per thread, each scanning a share of the
    /// candidates (a candidate's gain depends on the episode only, not on which copy).
    sims: Vec<Sim<D>>,
    /// `oracle-nbv`: the moves left of the path to the chosen view.
    moves: Moves,
    /// Where nothing nearby raises qroi: `closest-frontier` through the planner.
    fallback: StepAgent<D>,
}

/// The true qroi of episode `ep`'s map, bringing the tracker up to date.
fn qroi_now<const D: usize>(truth: &mut Option<(Grid<f32, D>, QTracker<D>)>, ep: &Episode<D>) -> Result<f64> {
    let (gt, tracker) = truth.as_mut().ok_or_else(|| Error::input("oracle: act before reset"))?;
    Ok(tracker.update(&ep.sim.map, &ep.sim.stats, gt).qroi)
}

impl<const D: usize> Oracle<D> {
    /// The oracle `kind`, its fallback's random choices seeded by `seed`.
    pub fn new(kind: OracleKind, seed: u64) -> Self {
        Oracle {
            kind,
            truth: None,
            envs: Vec::new(),
            sims: Vec::new(),
            moves: Moves::default(),
            fallback: StepAgent::new(StepPolicyKind::Goal(PolicyKind::ClosestFrontier), seed),
        }
    }

    /// `oracle-1`: the true gain of every allowed action, each stepped on a copy of the env
    /// (the copy draws the same noise as the episode would: its random state is copied too).
    fn one_step(&mut self, turn: &Turn<'_, D>) -> Result<Option<usize>> {
        let (ep, shared) = (turn.map.ep, turn.map.shared);
        let base = qroi_now(&mut self.truth, ep)?;
        let (gt, tracker) = self.truth.as_ref().expect("updated");
        if self.envs.is_empty() {
            self.envs = (0..N_ACTIONS)
                .map(|_| {
                    let env = ExploreEnv::of_episode(shared.clone(), ep);
                    let n = env.observation_space().len();
                    (env, vec![0.0; n])
                })
                .collect();
        }
        let mask = turn.info.action_mask;
        let gains = self
            .envs
            .par_iter_mut()
            .enumerate()
            .filter(|(a, _)| mask[*a])
            .map(|(a, (env, obs))| {
                env.copy_episode(ep);
                env.step_into(a, obs)?;
                let e = env.episode().expect("an episode");
                Ok((a, tracker.clone().update(e.map(), e.stats(), gt).qroi - base))
            })
            .collect::<Result<Vec<(usize, f64)>>>()?;
        Ok(best(&gains).filter(|&(_, g)| g >= shared.cfg.oracle.min_gain).map(|(a, _)| a))
    }

    /// `oracle-nbv`: the next move towards the best view, planning a new one when the last
    /// path is done or blocked.
    fn view_step(&mut self, turn: &Turn<'_, D>) -> Result<Option<usize>> {
        if let Some(a) = self.moves.next(&turn.info) {
            return Ok(Some(a));
        }
        let (ep, shared) = (turn.map.ep, turn.map.shared);
        let (cfg, oc) = (&shared.cfg.policy, &shared.cfg.oracle);
        let Some(plan) = PlanningState::new(&ep.sim, &ep.view.fine, cfg) else {
            return Ok(None);
        };
        let view = plan.view(&ep.sim, cfg, Some(&shared.predictor));
        let cands = thin(nbv::candidates(&view), oc.candidates);
        if cands.is_empty() {
            return Ok(None);
        }
        let base = qroi_now(&mut self.truth, ep)?;
        let (gt, tracker) = self.truth.as_ref().expect("updated");
        let lanes = rayon::current_num_threads().clamp(1, cands.len());
        self.sims.truncate(lanes);
        while self.sims.len() < lanes {
            self.sims.push(ep.sim.clone());
        }
        let spec = plan.costmap.spec;
        let per = cands.len().div_ceil(lanes);
        // (candidate, gain, gain per step of its path), in candidate order.
        let scored: Vec<(usize, f64, f64)> = cands
            .par_chunks(per)
            .zip(self.sims.par_iter_mut())
            .flat_map_iter(|(chunk, sim)| {
                chunk
                    .iter()
                    .map(|&i| {
                        sim.clone_from(&ep.sim);
                        sim.teleport(spec.centre(spec.unlinear(i)));
                        let gain = tracker.clone().update(&sim.map, &sim.stats, gt).qroi - base;
                        (i, gain, gain / plan.dist[i].max(1) as f64)
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        let rated: Vec<(usize, f64)> = scored.iter().enumerate().map(|(k, s)| (k, s.2)).collect();
        let Some((k, _)) = best(&rated) else {
            return Ok(None);
        };
        let (cell, gain, _) = scored[k];
        if gain < oc.min_gain {
            return Ok(None);
        }
        let path = plan.costmap.path(plan.robot_cell, spec.unlinear(cell));
        Ok(path.and_then(|p| self.moves.start(&p, &turn.info.action_mask)))
    }
}

/// The entry of the largest value; ties go to the first (deterministic).
fn best(scored: &[(usize, f64)]) -> Option<(usize, f64)> {
    scored.iter().copied().fold(None, |b, x| match b {
        Some(b) if b.1 >= x.1 => Some(b),
        _ => Some(x),
    })
}

/// At most `k` of `items`, evenly spread (all of them when there are no more than `k`).
fn thin(items: Vec<usize>, k: usize) -> Vec<usize> {
    if items.len() <= k {
        return items;
    }
    (0..k).map(|j| items[j * items.len() / k]).collect()
}

impl<const D: usize> Agent<D> for Oracle<D> {
    fn name(&self) -> String {
        self.kind.name().to_string()
    }

    fn reset(&mut self, turn: &Turn<'_, D>) -> Result<()> {
        self.truth = Some(truth_tracker(&turn.map.ep.sim, turn.map.shared.cfg.map.cuboid));
        self.moves.clear();
        self.fallback.reset(turn)
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        let own = match self.kind {
            OracleKind::OneStep => self.one_step(turn)?,
            OracleKind::Nbv => self.view_step(turn)?,
        };
        match own {
            Some(a) => {
                // The robot leaves the fallback's plan: it plans afresh when next needed.
                self.fallback.forget();
                Ok(a)
            }
            None => self.fallback.act(turn),
        }
    }
}

/// The oracle `kind` as an agent of `D`-dimensional episodes, its fallback seeded by `seed`.
pub fn make_oracle<const D: usize>(kind: OracleKind, seed: u64) -> Box<dyn Agent<D>> {
    Box::new(Oracle::<D>::new(kind, seed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::{ResetOptions, TaskShared, load};
    use std::sync::Arc;

    fn shared(name: &str) -> Arc<TaskShared> {
        TaskShared::new(load(name).unwrap().0).unwrap()
    }

    fn reset<const D: usize>(sh: &Arc<TaskShared>, seed: u64) -> (ExploreEnv<D>, Vec<f32>) {
        let mut env = ExploreEnv::<D>::new(sh.clone()).unwrap();
        let mut obs = vec![0.0; env.observation_space().len()];
        env.reset_into(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
        (env, obs)
    }

    /// The env's state that a step changes, for comparing copies: the map's voxels, the
    /// statistics, the pose.
    fn state<const D: usize>(env: &ExploreEnv<D>) -> (Vec<f32>, Vec<u32>, [f32; 2], usize) {
        let e = env.episode().unwrap();
        let n = (0..e.stats().spec.len()).map(|i| e.stats().n_obs(i)).collect();
        (e.map().probabilities(), n, [e.sim.pose.x, e.sim.pose.y], e.step)
    }

    fn copies_step_as_the_episode<const D: usize>(task: &str) {
        let sh = shared(task);
        let (mut a, mut obs_a) = reset::<D>(&sh, 11);
        // A copy made afresh, and one made over the storage of another episode's env.
        let mut b = ExploreEnv::of_episode(sh.clone(), a.episode().unwrap());
        let (mut c, _) = reset::<D>(&sh, 12);
        c.copy_episode(a.episode().unwrap());
        let (mut obs_b, mut obs_c) = (obs_a.clone(), obs_a.clone());
        for _ in 0..3 {
            let act = (1..N_ACTIONS).find(|&k| a.action_mask()[k]).unwrap_or(0);
            let ta = a.step_into(act, &mut obs_a).unwrap();
            let tb = b.step_into(act, &mut obs_b).unwrap();
            let tc = c.step_into(act, &mut obs_c).unwrap();
            assert_eq!((ta.reward, ta.info), (tb.reward, tb.info));
            assert_eq!((ta.reward, ta.info), (tc.reward, tc.info));
            assert!(obs_a == obs_b && obs_a == obs_c, "{task}: observations differ");
            let s = state(&a);
            assert!(s == state(&b) && s == state(&c), "{task}: the copies' maps differ");
        }
    }

    #[test]
    fn a_copy_of_an_episode_steps_exactly_as_the_episode() {
        copies_step_as_the_episode::<2>("quality-2d");
        copies_step_as_the_episode::<3>("quality-3d");
    }

    #[test]
    fn oracle_1_takes_the_move_of_the_largest_true_gain() {
        let sh = shared("quality-2d");
        let qroi = |env: &ExploreEnv<2>| {
            let (gt, mut t) = env.q_tracker().unwrap();
            let e = env.episode().unwrap();
            t.update(e.map(), e.stats(), &gt).qroi
        };
        let mut checked = 0;
        for seed in [3, 4] {
            let (mut env, mut obs) = reset::<2>(&sh, seed);
            let mut oracle = Oracle::<2>::new(OracleKind::OneStep, 1);
            oracle.reset(&env.turn(&obs).unwrap()).unwrap();
            let mut played = Vec::new();
            for _ in 0..4 {
                // Each allowed action played from a fresh replay of the episode so far.
                let base = qroi(&env);
                let mask = env.action_mask();
                let gains: Vec<(usize, f64)> = (0..N_ACTIONS)
                    .filter(|&k| mask[k])
                    .map(|k| {
                        let (mut e, mut o) = reset::<2>(&sh, seed);
                        for &p in &played {
                            e.step_into(p, &mut o).unwrap();
                        }
                        e.step_into(k, &mut o).unwrap();
                        (k, qroi(&e) - base)
                    })
                    .collect();
                let want = best(&gains).filter(|g| g.1 >= sh.cfg.oracle.min_gain).map(|g| g.0);
                let got = oracle.act(&env.turn(&obs).unwrap()).unwrap();
                if let Some(w) = want {
                    assert_eq!(got, w, "seed {seed}: gains {gains:?}");
                    checked += 1;
                }
                env.step_into(got, &mut obs).unwrap();
                played.push(got);
            }
        }
        assert!(checked >= 6, "only {checked} of 8 steps above min_gain");
    }

    #[test]
    fn oracle_nbv_plays_the_same_for_any_thread_count() {
        let sh = shared("quality-2d");
        let play = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let (mut env, mut obs) = reset::<2>(&sh, 5);
                let mut oracle = Oracle::<2>::new(OracleKind::Nbv, 2);
                oracle.reset(&env.turn(&obs).unwrap()).unwrap();
                (0..25)
                    .map(|_| {
                        let a = oracle.act(&env.turn(&obs).unwrap()).unwrap();
                        assert!(env.action_mask()[a], "a refused move");
                        env.step_into(a, &mut obs).unwrap();
                        a
                    })
                    .collect::<Vec<usize>>()
            })
        };
        let one = play(1);
        assert!(one.iter().any(|&a| a != 0), "it moves: {one:?}");
        assert_eq!(one, play(3));
    }

    #[test]
    fn thinning_spreads_evenly_and_best_takes_the_first_of_ties() {
        assert_eq!(thin((0..10).collect(), 4), [0, 2, 5, 7]);
        assert_eq!(thin(vec![3, 4], 4), [3, 4]);
        assert_eq!(best(&[(0, 1.0), (1, 2.0), (2, 2.0)]), Some((1, 2.0)));
        assert_eq!(best(&[]), None);
    }
}

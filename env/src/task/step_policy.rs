//! Step policies: what chooses one of the 9 actions each step. The goal policies of #5 run
//! through the planner (a goal, a shortest path of free 1 m cells, its moves one by one,
//! replanned when the next move is no longer allowed), so learned agents and baselines run in
//! exactly the same env; `random` draws uniformly among the allowed actions.

use super::{ExploreEnv, N_ACTIONS};
use crate::error::{Error, Result};
use crate::explore::Plan;
use crate::policy::{self, Policy, PolicyKind, path_to_actions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// A step policy by name: `random` or a goal policy of #5.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepPolicyKind {
    Random,
    Goal(PolicyKind),
}

impl StepPolicyKind {
    pub fn name(&self) -> &'static str {
        match self {
            StepPolicyKind::Random => "random",
            StepPolicyKind::Goal(k) => k.name(),
        }
    }

    pub fn parse(s: &str) -> Result<StepPolicyKind> {
        if s == "random" {
            return Ok(StepPolicyKind::Random);
        }
        PolicyKind::parse(s).map(StepPolicyKind::Goal).map_err(|_| {
            Error::input(format!(
                "unknown policy `{s}`: allowed all, random, {}",
                PolicyKind::ALL.map(|k| k.name()).join(", ")
            ))
        })
    }

    /// `all` (every goal policy and `random`) or a comma-separated list.
    pub fn parse_list(s: &str) -> Result<Vec<StepPolicyKind>> {
        if s == "all" {
            let mut v: Vec<StepPolicyKind> =
                PolicyKind::ALL.iter().map(|&k| StepPolicyKind::Goal(k)).collect();
            v.push(StepPolicyKind::Random);
            return Ok(v);
        }
        policy::parse_names(s, Self::parse)
    }
}

/// Chooses the next action from the env's state.
pub trait StepPolicy<const D: usize>: Send {
    fn kind(&self) -> StepPolicyKind;
    /// The next action (always one the env's mask allows).
    fn act(&mut self, env: &ExploreEnv<D>) -> usize;
    /// Forget the current plan (a new episode).
    fn reset(&mut self);
}

/// The step policy `kind`, its random choices seeded by `seed`.
pub fn make_step_policy<const D: usize>(kind: StepPolicyKind, seed: u64) -> Box<dyn StepPolicy<D>> {
    let rng = ChaCha8Rng::seed_from_u64(seed);
    match kind {
        StepPolicyKind::Random => Box::new(RandomStep { rng }),
        StepPolicyKind::Goal(k) => {
            Box::new(GoalStep { goal: policy::make(k, seed ^ 0x60A1), kind: k, queue: VecDeque::new(), rng })
        }
    }
}

/// Uniform over the allowed actions.
fn random_allowed(mask: &[bool; N_ACTIONS], rng: &mut ChaCha8Rng) -> usize {
    let allowed: Vec<usize> = (0..N_ACTIONS).filter(|&a| mask[a]).collect();
    allowed[rng.random_range(0..allowed.len())]
}

struct RandomStep {
    rng: ChaCha8Rng,
}

impl<const D: usize> StepPolicy<D> for RandomStep {
    fn kind(&self) -> StepPolicyKind {
        StepPolicyKind::Random
    }
    fn act(&mut self, env: &ExploreEnv<D>) -> usize {
        random_allowed(&env.action_mask(), &mut self.rng)
    }
    fn reset(&mut self) {}
}

/// A goal policy of #5 and the planner.
struct GoalStep<const D: usize> {
    goal: Box<dyn Policy<D>>,
    kind: PolicyKind,
    queue: VecDeque<u8>,
    rng: ChaCha8Rng,
}

impl<const D: usize> StepPolicy<D> for GoalStep<D> {
    fn kind(&self) -> StepPolicyKind {
        StepPolicyKind::Goal(self.kind)
    }

    fn reset(&mut self) {
        self.queue.clear();
    }

    fn act(&mut self, env: &ExploreEnv<D>) -> usize {
        let e = env.ep.as_ref().expect("an episode");
        if e.collision {
            // The last move was refused: the robot did not move, the rest of the plan is stale.
            self.queue.clear();
        }
        // The env's mask also leaves out moves it refused earlier from this cell, so a plan
        // through one is dropped here and replanned.
        let mask = env.action_mask();
        if let Some(&a) = self.queue.front()
            && mask[a as usize]
        {
            self.queue.pop_front();
            return a as usize;
        }
        self.queue.clear();
        let cfg = &env.shared.cfg.policy;
        if let Some(plan) = Plan::new(&e.sim, &e.view.fine, cfg) {
            let view = plan.view(&e.sim, cfg, Some(&env.shared.predictor));
            if let Some(d) = self.goal.choose(&view)
                && let Some(path) = plan.costmap.path(plan.robot_cell, d.cell)
            {
                self.queue.extend(path_to_actions(&path));
            }
        }
        match self.queue.pop_front() {
            Some(a) if mask[a as usize] && a != 0 => a as usize,
            // No goal or no path: a random allowed move.
            _ => {
                self.queue.clear();
                random_allowed(&mask, &mut self.rng)
            }
        }
    }
}

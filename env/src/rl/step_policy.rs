//! Step policies: what chooses one of the 9 actions each step. The goal policies (SPEC §9) run
//! through the planner (a goal, a shortest path of free 1 m cells, its moves one by one,
//! replanned when the next move is no longer allowed), so learned agents and baselines run in
//! exactly the same env; `random` draws uniformly among the allowed actions.

use super::N_ACTIONS;
use super::agent::{Agent, Turn};
use crate::error::{Error, Result};
use crate::explore::PlanningState;
use crate::goal::{self, Policy, PolicyKind, path_to_actions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// A step policy by name: `random` or a goal policy (SPEC §9).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepPolicyKind {
    /// `random`: uniform over the allowed actions.
    Random,
    /// A goal policy of SPEC §9, its goals reached through the planner.
    Goal(PolicyKind),
}

impl StepPolicyKind {
    /// The CLI name: `random` or the goal policy's.
    pub fn name(&self) -> &'static str {
        match self {
            StepPolicyKind::Random => "random",
            StepPolicyKind::Goal(k) => k.name(),
        }
    }

    /// A step policy name, or an error listing the allowed ones.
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
        goal::parse_names(s, Self::parse)
    }
}

/// The step policy `kind`, its random choices seeded by `seed`.
pub fn make_step_policy<const D: usize>(kind: StepPolicyKind, seed: u64) -> Box<dyn Agent<D>> {
    Box::new(StepAgent::new(kind, seed))
}

/// Uniform over the allowed actions.
fn random_allowed(mask: &[bool; N_ACTIONS], rng: &mut ChaCha8Rng) -> usize {
    let allowed: Vec<usize> = (0..N_ACTIONS).filter(|&a| mask[a]).collect();
    allowed[rng.random_range(0..allowed.len())]
}

/// A step policy as an [`Agent`]: `random`, or a goal policy and the planner.
pub struct StepAgent<const D: usize> {
    kind: StepPolicyKind,
    goal: Option<GoalStep<D>>,
    rng: ChaCha8Rng,
}

/// A goal policy and the moves of its current plan.
struct GoalStep<const D: usize> {
    goal: Box<dyn Policy<D>>,
    moves: Moves,
}

/// The moves of a planned path, taken one by one while each is still allowed (the planner of
/// the goal policies and of `oracle-nbv`).
#[derive(Default)]
pub(crate) struct Moves(VecDeque<u8>);

impl Moves {
    /// The plan's next move, if the last move went through and this one is allowed; else the
    /// plan is dropped (the env's mask also leaves out moves it refused earlier from this
    /// cell, so a plan through one is replanned).
    pub(crate) fn next(&mut self, info: &super::Info) -> Option<usize> {
        if !info.collision
            && let Some(&a) = self.0.front()
            && info.action_mask[a as usize]
        {
            self.0.pop_front();
            return Some(a as usize);
        }
        self.0.clear();
        None
    }

    /// Follow `path` (costmap cells from the robot's) from now on: its first move, if that is
    /// an allowed move (else the plan is dropped).
    pub(crate) fn start(&mut self, path: &[crate::grid::Cell2], mask: &[bool; N_ACTIONS]) -> Option<usize> {
        self.0.clear();
        self.0.extend(path_to_actions(path));
        match self.0.pop_front() {
            Some(a) if mask[a as usize] && a != 0 => Some(a as usize),
            _ => {
                self.0.clear();
                None
            }
        }
    }

    /// Drop the plan.
    pub(crate) fn clear(&mut self) {
        self.0.clear();
    }
}

impl<const D: usize> StepAgent<D> {
    /// The step policy `kind`, its random choices seeded by `seed`.
    pub fn new(kind: StepPolicyKind, seed: u64) -> Self {
        let goal = match kind {
            StepPolicyKind::Random => None,
            StepPolicyKind::Goal(k) => Some(GoalStep {
                goal: goal::make(k, crate::seeds::goal_policy(seed)),
                moves: Moves::default(),
            }),
        };
        StepAgent { kind, goal, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// Which step policy this is.
    pub fn kind(&self) -> StepPolicyKind {
        self.kind
    }

    /// Drop the current plan (a new episode, or a recovery starting).
    pub fn forget(&mut self) {
        if let Some(g) = &mut self.goal {
            g.moves.clear();
        }
    }
}

impl<const D: usize> Agent<D> for StepAgent<D> {
    fn name(&self) -> String {
        self.kind.name().to_string()
    }

    fn reset(&mut self, _turn: &Turn<'_, D>) -> Result<()> {
        self.forget();
        Ok(())
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        Ok(match &mut self.goal {
            None => random_allowed(&turn.info.action_mask, &mut self.rng),
            Some(g) => g.choose(turn, &mut self.rng),
        })
    }
}

impl<const D: usize> GoalStep<D> {
    fn choose(&mut self, turn: &Turn<'_, D>, rng: &mut ChaCha8Rng) -> usize {
        if let Some(a) = self.moves.next(&turn.info) {
            return a;
        }
        let mask = turn.info.action_mask;
        let (sim, shared) = (turn.map.sim(), turn.map.shared);
        let cfg = &shared.cfg.policy;
        if let Some(plan) = PlanningState::new(sim, &turn.map.ground().fine, cfg) {
            let view = plan.view(sim, cfg, Some(&shared.predictor));
            if let Some(d) = self.goal.choose(&view)
                && let Some(path) = plan.costmap.path(plan.robot_cell, d.cell)
                && let Some(a) = self.moves.start(&path, &mask)
            {
                return a;
            }
        }
        // No goal or no path: a random allowed move.
        random_allowed(&mask, rng)
    }
}

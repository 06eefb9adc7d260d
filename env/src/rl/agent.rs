//! The agent interface: what chooses the action of each step in the RL env (SPEC §10). The
//! built-in step policies (`random`, the goal policies through the planner) implement it, the
//! evaluator's MuZero player does, and so can a user's own policy: `sylva eval --task` and
//! `sylva_eval::task::run` measure every agent the same way.
//!
//! An agent sees a [`Turn`]: the observation vector, the step's [`Info`] and read access to the
//! robot's own map ([`RobotMap`]). None of them holds the ground truth.

use super::env::{Episode, GroundView, TaskShared};
use super::{Info, TaskConfig};
use crate::error::Result;
use crate::grid::OccupancyMap;
use crate::predictor::Heatmap;
use crate::sim::Sim;
use crate::stats::ViewpointStats;

/// What the robot has built so far, read-only: its occupancy map, viewpoint statistics, the
/// 1 m ground view (the costmap of SPEC §9) and the predicted-quality heatmap.
#[derive(Clone, Copy)]
pub struct RobotMap<'a, const D: usize> {
    pub(crate) ep: &'a Episode<D>,
    pub(crate) shared: &'a std::sync::Arc<TaskShared>,
}

impl<'a, const D: usize> RobotMap<'a, D> {
    /// The probabilistic map (SPEC §3).
    pub fn map(&self) -> &'a OccupancyMap<D> {
        &self.ep.sim.map
    }

    /// The viewpoint statistics per cuboid (SPEC §7).
    pub fn stats(&self) -> &'a ViewpointStats<D> {
        &self.ep.sim.stats
    }

    /// The 1 m ground cells (free / unknown / lethal) and the map's ground projection.
    pub fn ground(&self) -> &'a GroundView {
        &self.ep.view
    }

    /// The predicted-quality heatmap of the ground layer (SPEC §8).
    pub fn heatmap(&self) -> &'a Heatmap {
        &self.ep.heat
    }

    /// The task being played.
    pub fn task(&self) -> &'a TaskConfig {
        &self.shared.cfg
    }

    /// The simulation, for the built-in goal policies' planner (it reads the pose and the map;
    /// the simulation also holds the world, which an agent must not see).
    pub(crate) fn sim(&self) -> &'a Sim<D> {
        &self.ep.sim
    }
}

/// What an agent is given at each step: the observation (C × H × W, as written by
/// `Env::reset` / `Env::step`), the step's info (its `action_mask` says which actions are
/// allowed) and the robot's map.
#[derive(Clone, Copy)]
pub struct Turn<'a, const D: usize> {
    /// The observation, C × H × W.
    pub obs: &'a [f32],
    /// The step's info.
    pub info: Info,
    /// Read access to the robot's map.
    pub map: RobotMap<'a, D>,
}

/// A policy for the RL env: one instance plays one episode at a time.
///
/// `reset` sees the episode's first turn, then `act` is called once per step with the turn
/// after the previous step, until the episode ends. An action the mask leaves out is refused by
/// the env (the robot stays, a collision penalty is paid); an action outside `0..9` is an error.
///
/// ```
/// use sylva_env::error::Result;
/// use sylva_env::rl::{Agent, Turn};
///
/// /// Always the first allowed move, else stay.
/// struct FirstMove;
///
/// impl<const D: usize> Agent<D> for FirstMove {
///     fn reset(&mut self, _turn: &Turn<'_, D>) -> Result<()> {
///         Ok(())
///     }
///     fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
///         Ok((1..9).find(|&a| turn.info.action_mask[a]).unwrap_or(0))
///     }
/// }
/// ```
pub trait Agent<const D: usize>: Send {
    /// A new episode begins with `turn` (its first observation).
    fn reset(&mut self, turn: &Turn<'_, D>) -> Result<()>;

    /// The action of the next step (0 = stay, 1..=8 the moves of SPEC §10).
    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize>;

    /// A name for reports and errors.
    fn name(&self) -> String {
        std::any::type_name::<Self>().rsplit("::").next().unwrap_or("agent").to_string()
    }
}

/// An agent of either dimension, as [`AnyEnv`](super::AnyEnv) is an env of either: what a
/// caller that picks the dimension from a task's `dims` holds.
pub enum AnyAgent {
    /// An agent of 2D episodes.
    D2(Box<dyn Agent<2>>),
    /// An agent of 3D episodes.
    D3(Box<dyn Agent<3>>),
}

impl AnyAgent {
    /// The agent's dimension: 2 or 3.
    pub fn dims(&self) -> usize {
        match self {
            AnyAgent::D2(_) => 2,
            AnyAgent::D3(_) => 3,
        }
    }
}

//! Goal selection for exploration (SPEC §9, thesis §6.2): the four viewpoint-statistics
//! Next-Best-View policies (eq 6.1–6.4), `nbv-quality` (gain = increase of predicted quality,
//! the thesis's proposed combination, §6.3.2), their next-best-trajectory forms on RRT*
//! (`nbt-<stat>`, thesis §6.4.4), the receding-horizon planner `rh-nbv` (Bircher et al. 2016),
//! and the frontier / random baselines. All of them choose a goal in a cell of the 1 m costmap,
//! the ground projection of the statistics grid G.

pub mod costmap;
pub mod nbt;
pub mod nbv;
pub mod rh_nbv;
pub mod rrt;

pub use costmap::{Costmap, path_to_actions};
pub use nbt::NbtConfig;
pub use nbv::Stat;
pub use rh_nbv::RhNbvConfig;

use crate::error::{Error, Result, check_range};
use crate::grid::{Cell, Cell2, Grid, OccupancyMap};
use crate::predictor::Predictor;
use crate::sensor::LidarConfig;
use crate::stats::ViewpointStats;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How E\[I\] aggregates the per-cuboid gains (eq 6.2: the mean; the authors' code: the sum).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Aggregate {
    /// E\[I\] is the mean gain of the visible cuboids (eq 6.2).
    Mean,
    /// E\[I\] is the sum of their gains (the authors' code).
    Sum,
}

/// The r_min gain: eq 6.1's surprisal |log ŝ − log s₀|, or the authors' code's linear s₀ − ŝ.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RminGain {
    /// |log ŝ − log s₀| when ŝ < s₀ (eq 6.1).
    Surprisal,
    /// s₀ − ŝ when ŝ < s₀ (the authors' code).
    Linear,
}

/// The goal policies' constants, the `[policy]` table of task and NBV-XP configs (SPEC §9 defaults).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct NbvConfig {
    /// Candidates lie within this distance of the robot, metres; also the cost normalizer.
    pub search_range: f32,
    /// Cuboids farther than this from a candidate are not visible, metres.
    pub sensor_range: f32,
    /// α of eq 6.3.
    pub alpha: f64,
    /// Statistics are clamped to at least this before the log of eq 6.1.
    pub clamp: f64,
    /// How E\[I\] combines the per-cuboid gains (SPEC §9, eq 6.2).
    pub aggregate: Aggregate,
    /// The form of the r_min gain (SPEC §9, eq 6.1).
    pub r_min_gain: RminGain,
    /// A voxel with p above this blocks visibility (and marks a cuboid U_occ for the predictor).
    pub occupied_threshold: f32,
    /// A 1 m costmap cell is known when at least this share of its map cells is.
    pub min_known: f64,
    /// `nbv-quality`'s predictor: `default-2d`, `default-3d` (built in) or a file.
    pub predictor: Option<String>,
    /// `[policy.rh_nbv]`: the receding-horizon planner (configs/planners/rh-nbv.toml).
    #[serde(deserialize_with = "crate::config::over_preset")]
    pub rh_nbv: RhNbvConfig,
    /// `[policy.nbt]`: the next-best-trajectory planner (configs/planners/nbt.toml).
    #[serde(deserialize_with = "crate::config::over_preset")]
    pub nbt: NbtConfig,
}

impl Default for NbvConfig {
    fn default() -> Self {
        NbvConfig {
            search_range: 10.0,
            sensor_range: 20.0,
            alpha: 2.0,
            clamp: 1e-3,
            aggregate: Aggregate::Mean,
            r_min_gain: RminGain::Surprisal,
            occupied_threshold: 0.8,
            min_known: 0.5,
            predictor: None,
            rh_nbv: RhNbvConfig::default(),
            nbt: NbtConfig::default(),
        }
    }
}

impl crate::config::Validate for NbvConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "policy.search_range", self.search_range, 1.0, 1000.0)?;
        check_range(f, "policy.sensor_range", self.sensor_range, 0.5, 1000.0)?;
        check_range(f, "policy.alpha", self.alpha, 0.0, 1e6)?;
        check_range(f, "policy.clamp", self.clamp, 1e-12, 1.0)?;
        check_range(f, "policy.occupied_threshold", self.occupied_threshold, 0.5, 0.999)?;
        check_range(f, "policy.min_known", self.min_known, 0.0, 1.0)?;
        crate::config::Validate::validate(&self.rh_nbv, f)?;
        crate::config::Validate::validate(&self.nbt, f)
    }
}

/// The policies of SPEC §9, by their CLI names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum PolicyKind {
    /// A Next-Best-View policy maximizing E\[U\] (eq 6.3–6.4) with the gain of `Stat`.
    Nbv(Stat),
    /// A next-best-trajectory policy: the RRT* path of the highest E\[U\] for `Stat`.
    Nbt(Stat),
    /// `rh-nbv`: the receding-horizon NBV planner (Bircher et al. 2016).
    RhNbv,
    /// `closest-frontier`: the reachable frontier cell nearest by path length.
    ClosestFrontier,
    /// `random-frontier`: a reachable frontier cell drawn uniformly.
    RandomFrontier,
    /// `random-free`: a reachable known-free cell drawn uniformly.
    RandomFree,
}

impl PolicyKind {
    /// Every policy, in report order: the four statistics policies and nbv-quality, their
    /// next-best-trajectory forms, rh-nbv, the frontier and random baselines.
    pub const ALL: [PolicyKind; 14] = [
        PolicyKind::Nbv(Stat::NObs),
        PolicyKind::Nbv(Stat::RMin),
        PolicyKind::Nbv(Stat::NOmega),
        PolicyKind::Nbv(Stat::Sigma),
        PolicyKind::Nbv(Stat::Quality),
        PolicyKind::Nbt(Stat::NObs),
        PolicyKind::Nbt(Stat::RMin),
        PolicyKind::Nbt(Stat::NOmega),
        PolicyKind::Nbt(Stat::Sigma),
        PolicyKind::Nbt(Stat::Quality),
        PolicyKind::RhNbv,
        PolicyKind::ClosestFrontier,
        PolicyKind::RandomFrontier,
        PolicyKind::RandomFree,
    ];

    /// The CLI name (`nbv-nobs`, …, `random-free`).
    pub fn name(&self) -> &'static str {
        match self {
            PolicyKind::Nbv(Stat::NObs) => "nbv-nobs",
            PolicyKind::Nbv(Stat::RMin) => "nbv-rmin",
            PolicyKind::Nbv(Stat::NOmega) => "nbv-nomega",
            PolicyKind::Nbv(Stat::Sigma) => "nbv-sigma",
            PolicyKind::Nbv(Stat::Quality) => "nbv-quality",
            PolicyKind::Nbt(Stat::NObs) => "nbt-nobs",
            PolicyKind::Nbt(Stat::RMin) => "nbt-rmin",
            PolicyKind::Nbt(Stat::NOmega) => "nbt-nomega",
            PolicyKind::Nbt(Stat::Sigma) => "nbt-sigma",
            PolicyKind::Nbt(Stat::Quality) => "nbt-quality",
            PolicyKind::RhNbv => "rh-nbv",
            PolicyKind::ClosestFrontier => "closest-frontier",
            PolicyKind::RandomFrontier => "random-frontier",
            PolicyKind::RandomFree => "random-free",
        }
    }

    /// A policy name, or an error listing the allowed ones.
    pub fn parse(s: &str) -> Result<PolicyKind> {
        Self::ALL.iter().copied().find(|k| k.name() == s).ok_or_else(|| {
            Error::input(format!(
                "unknown policy `{s}`: allowed all, {}",
                Self::ALL.map(|k| k.name()).join(", ")
            ))
        })
    }

    /// `all` or a comma-separated list of names.
    pub fn parse_list(s: &str) -> Result<Vec<PolicyKind>> {
        if s == "all" {
            return Ok(Self::ALL.to_vec());
        }
        parse_names(s, Self::parse)
    }

    /// The one-step policy a next-best-trajectory policy extends: `nbt-<stat>` → `nbv-<stat>`.
    pub fn one_step(&self) -> Option<PolicyKind> {
        match self {
            PolicyKind::Nbt(stat) => Some(PolicyKind::Nbv(*stat)),
            _ => None,
        }
    }

    /// Whether this is a baseline: a policy that does not use the viewpoint statistics
    /// (frontier, random, rh-nbv).
    pub fn is_baseline(&self) -> bool {
        !matches!(self, PolicyKind::Nbv(_) | PolicyKind::Nbt(_))
    }
}

/// What a policy sees when it decides: the planning grid and distances, the robot, the map and
/// the statistics (for visibility and gains), and the predictor for `nbv-quality`.
pub struct View<'a, const D: usize> {
    /// The 1 m planning grid (SPEC §9).
    pub costmap: &'a Costmap,
    /// BFS steps from the robot's cell (`u32::MAX`: unreachable), per costmap cell.
    pub dist: &'a [u32],
    /// The robot's costmap cell.
    pub robot_cell: Cell2,
    /// The robot's position and the lidar's origin height (3D).
    pub robot: [f32; 2],
    /// The lidar's height above the ground, metres (the z of the simulated views in 3D).
    pub sensor_z: f32,
    /// The robot's occupancy map (SPEC §3), for the visibility tests.
    pub map: &'a OccupancyMap<D>,
    /// The viewpoint statistics G (SPEC §7) from which Ĝ is predicted.
    pub stats: &'a ViewpointStats<D>,
    /// The quality predictor of `nbv-quality` (without it, that policy's gains are 0).
    pub predictor: Option<&'a Predictor>,
    /// The policy constants.
    pub cfg: &'a NbvConfig,
    /// The map's ground projection where the robot's centre may not go: inflated obstacles
    /// and unknown cells, the robot's surroundings opened (`PlanningState`; the tree
    /// planners' free space).
    pub no_go: &'a Grid<bool, 2>,
    /// The robot's lidar (the gain of `rh-nbv`).
    pub lidar: &'a LidarConfig,
}

impl<const D: usize> View<'_, D> {
    /// Whether the ground point `p` is inside the map and not in `no_go`.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        crate::grid::projection_cell(&self.no_go.spec, [p[0] as f32, p[1] as f32])
            .is_some_and(|c| !*self.no_go.get(c))
    }

    /// The ground box of the map, metres.
    pub fn ground_box(&self) -> ([f64; 2], [f64; 2]) {
        let s = &self.no_go.spec;
        let hi = s.max_corner();
        ([s.origin[0] as f64, s.origin[1] as f64], [hi[0] as f64, hi[1] as f64])
    }

    /// The first of `points` whose costmap cell is in the grid and not the robot's.
    pub fn first_off_robot_cell(&self, points: &[[f64; 2]]) -> Option<usize> {
        points.iter().position(|p| {
            self.costmap.cell_at([p[0] as f32, p[1] as f32]).is_some_and(|c| c != self.robot_cell)
        })
    }

    /// A goal at the ground point `p` (`None` outside the costmap).
    pub fn decision_at(&self, p: [f64; 2], utility: f64, candidates: usize) -> Option<Decision> {
        let goal = [p[0] as f32, p[1] as f32];
        Some(Decision { cell: self.costmap.cell_at(goal)?, goal, utility, candidates })
    }

    /// Reachable cells of the costmap other than the robot's, whose state passes `keep`.
    fn reachable(&self, keep: impl Fn(usize) -> bool) -> Vec<usize> {
        let here = self.costmap.spec.linear(self.robot_cell);
        (0..self.dist.len()).filter(|&i| i != here && self.dist[i] != u32::MAX && keep(i)).collect()
    }
}

/// A chosen goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// The chosen costmap cell.
    pub cell: Cell2,
    /// The cell's centre, metres.
    pub goal: [f32; 2],
    /// E\[U\] of the goal (NBV policies), else 0.
    pub utility: f64,
    /// How many goals the policy chose among.
    pub candidates: usize,
}

/// Goal selection: the `Policy` trait every exploration policy implements.
pub trait Policy<const D: usize>: Send {
    /// Which policy this is.
    fn kind(&self) -> PolicyKind;
    /// The next goal, or `None` when the policy has none left (nothing reachable).
    fn choose(&mut self, view: &View<'_, D>) -> Option<Decision>;
}

/// The policy `kind`, its random choices seeded by `seed`.
pub fn make<const D: usize>(kind: PolicyKind, seed: u64) -> Box<dyn Policy<D>> {
    match kind {
        PolicyKind::Nbv(stat) => Box::new(nbv::Nbv { stat }),
        PolicyKind::Nbt(stat) => Box::new(nbt::Nbt::new(stat, seed)),
        PolicyKind::RhNbv => Box::new(rh_nbv::RhNbv::new(seed)),
        _ => Box::new(Baseline { kind, rng: ChaCha8Rng::seed_from_u64(seed) }),
    }
}

/// `closest-frontier`, `random-frontier`, `random-free` (SPEC §9).
struct Baseline {
    kind: PolicyKind,
    rng: ChaCha8Rng,
}

impl<const D: usize> Policy<D> for Baseline {
    fn kind(&self) -> PolicyKind {
        self.kind
    }

    fn choose(&mut self, view: &View<'_, D>) -> Option<Decision> {
        let cm = view.costmap;
        let cells = match self.kind {
            PolicyKind::RandomFree => view.reachable(|i| cm.cells[i] == Cell::Free),
            _ => view.reachable(|i| cm.is_frontier(i)),
        };
        if cells.is_empty() {
            return None;
        }
        let pick = match self.kind {
            // Nearest by path length; ties by cell index (deterministic).
            PolicyKind::ClosestFrontier => *cells.iter().min_by_key(|&&i| (view.dist[i], i)).unwrap(),
            _ => cells[self.rng.random_range(0..cells.len())],
        };
        Some(cm.decision(pick, 0.0, cells.len()))
    }
}

/// A comma-separated `--policies` list parsed by `parse`, duplicates dropped, order kept.
pub fn parse_names<T: PartialEq>(s: &str, parse: impl Fn(&str) -> Result<T>) -> Result<Vec<T>> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let k = parse(name)?;
        if !out.contains(&k) {
            out.push(k);
        }
    }
    if out.is_empty() {
        return Err(Error::input("--policies: empty list"));
    }
    Ok(out)
}

//! One exploration run of the NBV-XP experiment (SPEC §9, thesis §6.3.1): a policy picks a goal
//! on the map it has built so far, the robot goes there (teleport: one scan at the goal; husky:
//! driven along an A* path through known free space, scanning on the way), and the map's
//! quality is measured against the ground truth after every goal, until `stop_discovered` of
//! the ground plane is known or `max_goals` goals.

use crate::error::{Error, Result, check_range};
use crate::goal::{Costmap, NbvConfig, Policy, View};
use crate::grid::{Cell, Grid, GridSpec, OccupancyMap, TernaryGrid};
use crate::predictor::Predictor;
use crate::quality::{QTracker, QualityConfig};
use crate::robot::{Mode, planner};
use crate::roi::Roi;
use crate::sensor::LidarConfig;
use crate::sim::{Project, Sim, SimConfig};
use crate::stats::ViewpointStats;
use crate::world::World;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Stopping rule of a run (SPEC §9 defaults: 70 % discovered or 100 goals).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExploreConfig {
    /// Stop once this share of the region of interest's ground cells is known.
    pub stop_discovered: f64,
    /// Stop after this many goals.
    pub max_goals: usize,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        ExploreConfig { stop_discovered: 0.7, max_goals: 100 }
    }
}

impl crate::config::Validate for ExploreConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "explore.stop_discovered", self.stop_discovered, 0.01, 1.0)?;
        check_range(f, "explore.max_goals", self.max_goals, 1, 100_000)
    }
}

/// The state after one goal (step 0: after the first scan at the start).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct StepRow {
    /// Number of goals so far (0: the start).
    pub step: usize,
    /// Share of the region of interest's ground cells known.
    pub discovered: f64,
    /// Q (SPEC §5, eq 6.5) over the region of interest's observed cuboids.
    pub q: f64,
    /// Q_AHD: Q with 1 − AHD/(√D·RES) in U_occ (SPEC §5).
    pub q_ahd: f64,
    /// Q_all: Q over every cuboid of the region, unobserved ones at their worst values (SPEC §5).
    pub q_all: f64,
    /// Q with the thesis's min–max normalization (`quality::q_minmax`).
    pub q_minmax: f64,
    /// Q's parts (`quality::Summary`): mean COV over the observed U_occ cuboids, mean
    /// 1 − L1/N over the observed U_empty ones, and their numbers.
    pub q_occ: f64,
    /// Observed U_occ cuboids.
    pub n_occ: usize,
    /// Mean 1 − L1/N over the observed U_empty cuboids.
    pub q_empty: f64,
    /// Observed U_empty cuboids.
    pub n_empty: usize,
    /// Distance travelled so far, metres.
    pub path_m: f64,
    /// Time of this step's decision (costmap, distances, policy), milliseconds.
    pub decision_ms: f64,
    /// x of this step's goal, metres (step 0: the start position).
    pub goal_x: f32,
    /// y of this step's goal, metres (step 0: the start position).
    pub goal_y: f32,
    /// How many goals the policy chose among (0 at step 0).
    pub candidates: usize,
}

/// Run `policy` in `world` from its start until the stopping rule; `gt` is the ground truth on
/// the simulation's map grid (share it between runs of one world).
#[allow(clippy::too_many_arguments)]
pub fn explore<const D: usize>(
    world: &std::sync::Arc<World>,
    sim_cfg: SimConfig,
    policy: &mut dyn Policy<D>,
    policy_cfg: &NbvConfig,
    explore_cfg: &ExploreConfig,
    quality_cfg: &QualityConfig,
    predictor: Option<&Predictor>,
    gt: &Grid<f32, D>,
) -> Result<Vec<StepRow>>
where
    Sim<D>: Project,
{
    let mut sim = Sim::<D>::new(world, sim_cfg)?;
    if gt.spec.shape != sim.map.spec.shape {
        return Err(Error::input("ground truth and map grids differ"));
    }
    let n = sim.cfg.map.cuboid;
    sim.map.track_above(n, policy_cfg.occupied_threshold);
    let roi = Roi::new(&sim.stats.spec);
    let mut tracker = QTracker::<D>::new(
        sim.stats.spec.shape,
        n,
        crate::grid::decimal_f64(sim.cfg.map.res),
        quality_cfg.clone(),
        roi.filter(),
    );

    sim.scan();
    let mut rows = Vec::new();
    let mut path_m = 0.0f64;
    let mut last = [sim.pose.x, sim.pose.y];
    let mut counted = 0;
    let mut measure =
        |sim: &Sim<D>, step: usize, proj: &TernaryGrid, ms: f64, goal: [f32; 2], cands: usize| {
            for t in &sim.trajectory[counted..] {
                let p = [t.truth.x, t.truth.y];
                path_m += crate::robot::husky::dist(last, p) as f64;
                last = p;
            }
            counted = sim.trajectory.len();
            let s = tracker.update(&sim.map, &sim.stats, gt);
            StepRow {
                step,
                discovered: proj.discovered_ratio(roi.ground_box()),
                q: s.q,
                q_ahd: s.q_ahd,
                q_all: s.q_all,
                q_minmax: tracker.q_minmax(),
                q_occ: s.q_occ,
                n_occ: s.n_occ,
                q_empty: s.q_empty,
                n_empty: s.n_empty,
                path_m,
                decision_ms: ms,
                goal_x: goal[0],
                goal_y: goal[1],
                candidates: cands,
            }
        };
    let mut proj = sim.project();
    rows.push(measure(&sim, 0, &proj, 0.0, [sim.pose.x, sim.pose.y], 0));
    for step in 1..=explore_cfg.max_goals {
        if rows.last().is_some_and(|r: &StepRow| r.discovered >= explore_cfg.stop_discovered) {
            break;
        }
        let t0 = Instant::now();
        let Some(plan) = PlanningState::new(&sim, &proj, policy_cfg) else { break };
        let view = plan.view(&sim, policy_cfg, predictor);
        let decision = policy.choose(&view);
        let ms = 1e3 * t0.elapsed().as_secs_f64();
        let Some(d) = decision else { break };
        match sim.cfg.mode {
            Mode::Teleport => sim.teleport(d.goal),
            Mode::Husky => {
                let robot = [sim.pose.x, sim.pose.y];
                let path = fine_path(&proj, &plan.blocked, robot, d.goal).unwrap_or_else(|| {
                    // Through the 1 m cells' centres when the fine grid has no path.
                    let (cm, from) = (&plan.costmap, plan.robot_cell);
                    let cells = cm.path(from, d.cell).unwrap_or_else(|| vec![from, d.cell]);
                    cells.iter().map(|&c| cm.spec.centre(c)).collect()
                });
                sim.drive(path);
            }
        }
        proj = sim.project();
        rows.push(measure(&sim, step, &proj, ms, d.goal, d.candidates));
    }
    Ok(rows)
}

/// The planning state of one decision: the inflated obstacles, the 1 m costmap and the
/// breadth-first distances from the robot's cell.
pub struct PlanningState {
    /// The map's ground projection with its obstacles inflated by the robot radius (true:
    /// the robot's centre may not enter the cell).
    pub blocked: Grid<bool, 2>,
    /// The 1 m costmap (SPEC §9).
    pub costmap: Costmap,
    /// The robot's costmap cell.
    pub robot_cell: crate::grid::Cell2,
    /// Breadth-first steps from `robot_cell` per costmap cell (`u32::MAX`: unreachable).
    pub dist: Vec<u32>,
    /// `no_go` of the projection: where the robot's centre may not go.
    pub no_go: Grid<bool, 2>,
}

impl PlanningState {
    /// Plan from the current pose on the map's ground projection `proj`; `None` if the robot
    /// is outside the grid.
    pub fn new<const D: usize>(sim: &Sim<D>, proj: &TernaryGrid, cfg: &NbvConfig) -> Option<PlanningState> {
        Self::at(
            proj,
            sim.stats.spec.ground(),
            [sim.pose.x, sim.pose.y],
            sim.cfg.robot.radius,
            &sim.cfg.lidar,
            cfg,
        )
    }

    /// Plan from ground position `robot` on `proj` (a map's ground projection) for a robot of
    /// collision radius `radius` carrying `lidar`, on the costmap grid `ground` (the ground of
    /// the statistics grid); `None` if the robot is outside the grid. What `new` does for a
    /// simulated robot, for any map (`sylva assess`'s suggested views).
    pub fn at(
        proj: &TernaryGrid,
        ground: GridSpec<2>,
        robot: [f32; 2],
        radius: f32,
        lidar: &LidarConfig,
        cfg: &NbvConfig,
    ) -> Option<PlanningState> {
        let blocked = proj.inflate(radius);
        let costmap = Costmap::from_projection(proj, &blocked, ground, cfg.min_known);
        let robot_cell = costmap.cell_at(robot)?;
        let dist = costmap.bfs(robot_cell);
        let mut no_go = no_go(proj, &blocked);
        // The ground the lidar cannot see from where it stands (under its lowest beam).
        let blind = if lidar.planar || lidar.fov_min_deg >= 0.0 {
            0.0
        } else {
            lidar.height / (-lidar.fov_min_deg).to_radians().tan()
        };
        escape(&mut no_go, proj, robot, radius.max(blind));
        Some(PlanningState { blocked, costmap, robot_cell, dist, no_go })
    }

    /// What a policy sees from this plan.
    pub fn view<'a, const D: usize>(
        &'a self,
        sim: &'a Sim<D>,
        cfg: &'a NbvConfig,
        predictor: Option<&'a Predictor>,
    ) -> View<'a, D> {
        self.view_on(&sim.map, &sim.stats, [sim.pose.x, sim.pose.y], &sim.cfg.lidar, cfg, predictor)
    }

    /// What a policy sees from this plan, on `map` and `stats`, for the robot at ground
    /// position `robot` with `lidar` (whose height is the z of the views it simulates).
    pub fn view_on<'a, const D: usize>(
        &'a self,
        map: &'a OccupancyMap<D>,
        stats: &'a ViewpointStats<D>,
        robot: [f32; 2],
        lidar: &'a LidarConfig,
        cfg: &'a NbvConfig,
        predictor: Option<&'a Predictor>,
    ) -> View<'a, D> {
        View {
            costmap: &self.costmap,
            dist: &self.dist,
            robot_cell: self.robot_cell,
            robot,
            sensor_z: lidar.height,
            map,
            stats,
            predictor,
            cfg,
            no_go: &self.no_go,
            lidar,
        }
    }
}

/// The cells of the ground projection `proj` where the robot's centre may not go: obstacles
/// inflated by its radius (`blocked`) and unknown cells.
pub fn no_go(proj: &TernaryGrid, blocked: &Grid<bool, 2>) -> Grid<bool, 2> {
    Grid::from_fn(proj.spec, |i| blocked.data[i] || proj.data[i] == Cell::Unknown)
}

/// Open the cells of `no_go` within `radius` of the robot at `p` that hold no obstacle: an
/// obstacle found within the robot's radius puts it inside its own inflation, and a robot put
/// down where its lidar cannot see the ground (teleport) stands on unknown cells; the way out
/// is through them. The robot's own cell is always open.
fn escape(no_go: &mut Grid<bool, 2>, proj: &TernaryGrid, p: [f32; 2], radius: f32) {
    let spec = no_go.spec;
    let k = (radius / spec.res).ceil() as i64;
    let Some(c) = crate::grid::projection_cell(&spec, p) else { return };
    for dx in -k..=k {
        for dy in -k..=k {
            let (x, y) = (c[0] as i64 + dx, c[1] as i64 + dy);
            if x < 0 || y < 0 || x >= spec.shape[0] as i64 || y >= spec.shape[1] as i64 {
                continue;
            }
            let cell = [x as usize, y as usize];
            let q = spec.centre(cell);
            if (q[0] - p[0]).hypot(q[1] - p[1]) <= radius && *proj.get(cell) != Cell::Occupied {
                *no_go.get_mut(cell) = false;
            }
        }
    }
    // The robot's own cell, whatever it holds: the tree starts there.
    *no_go.get_mut(c) = false;
}

/// An A* path on the map's ground projection through known free cells clear of the inflated
/// obstacles, from `from` to `to` (metres, both included).
pub fn fine_path(
    proj: &TernaryGrid,
    blocked: &Grid<bool, 2>,
    from: [f32; 2],
    to: [f32; 2],
) -> Option<Vec<[f32; 2]>> {
    let spec = proj.spec;
    let (a, b) = (crate::grid::projection_cell(&spec, from)?, crate::grid::projection_cell(&spec, to)?);
    let mut no_go = no_go(proj, blocked);
    *no_go.get_mut(a) = false;
    let cells = planner::astar(&no_go, a, b)?;
    let mut pts: Vec<[f32; 2]> = std::iter::once(from)
        .chain(cells.iter().skip(1).map(|&c| {
            let p = spec.centre(c);
            [p[0], p[1]]
        }))
        .collect();
    *pts.last_mut().unwrap() = to;
    Some(pts)
}

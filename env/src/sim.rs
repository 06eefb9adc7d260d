//! A simulation run: a robot with a lidar in a world, building the occupancy map and the
//! viewpoint statistics, scan after scan (SPEC §1–§3, §7). 2D and 3D share this code: a 2D
//! simulation senses with a planar lidar in the same 3D scene and keeps the points' x, y.

use crate::error::{Error, Result};
use crate::grid::{Grid, GridSpec, MapConfig, OccupancyMap, ScanPoint, TernaryGrid};
use crate::robot::{HuskyState, Mode, Pose, PurePursuit, RobotConfig, noisy_pose, planner};
use crate::sensor::{Lidar, LidarConfig, Scan};
use crate::stats::ViewpointStats;
use crate::world::World;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::sync::Arc;
use sylva_core::phases::{Phase, timed};

/// What a simulation needs besides the world.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// The lidar preset.
    pub lidar: LidarConfig,
    /// Map and sensor-model constants (SPEC §3).
    pub map: MapConfig,
    /// Robot constants (SPEC §2).
    pub robot: RobotConfig,
    /// Localization-noise level (index into `robot.localization`).
    pub noise: usize,
    /// Control mode: `teleport` or `husky` (SPEC §2).
    pub mode: Mode,
    /// Seed of everything random in the run (range noise, localization noise, random goals).
    pub seed: u64,
    /// Keep every scan (for `--scans`).
    pub keep_scans: bool,
}

/// One row of `trajectory.csv`: the true pose and the estimate the scan was placed with.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TrajectoryRow {
    /// Index of the scan (0-based, one row per scan).
    pub scan: usize,
    /// Simulated time of the scan, seconds.
    pub t: f32,
    /// True pose of the robot.
    pub truth: Pose,
    /// Pose the scan was placed with: the true pose plus localization noise (SPEC §2).
    pub est: Pose,
}

/// A route for `simulate --route` (SPEC §2).
#[derive(Clone, Debug, PartialEq)]
pub enum Route {
    /// N random goals, uniform over the free space reachable from the start.
    Random(usize),
    /// Visit these positions in order.
    Waypoints(Vec<[f32; 2]>),
    /// Drive straight at asset ID from 15 m to 2 m away.
    Front(usize),
    /// Drive the same length and time along a line passing 3 m beside asset ID.
    Lat(usize),
}

impl std::str::FromStr for Route {
    type Err = Error;
    fn from_str(s: &str) -> Result<Route> {
        let bad =
            || Error::input(format!("--route `{s}`: allowed random:N, waypoints:FILE.csv, front:ID, lat:ID"));
        let (kind, arg) = s.split_once(':').ok_or_else(bad)?;
        let num = || arg.parse::<usize>().map_err(|_| bad());
        match kind {
            "random" => {
                let n = num()?;
                if n == 0 || n > 100_000 {
                    return Err(Error::input(format!("--route random:{n}: N must be in 1 ..= 100000")));
                }
                Ok(Route::Random(n))
            }
            "front" => Ok(Route::Front(num()?)),
            "lat" => Ok(Route::Lat(num()?)),
            "waypoints" => Ok(Route::Waypoints(read_waypoints(arg)?)),
            _ => Err(bad()),
        }
    }
}

/// Waypoints CSV: `x,y` per line (extra columns ignored), an optional header line.
pub fn read_waypoints(path: &str) -> Result<Vec<[f32; 2]>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::user_io(std::path::Path::new(path), e))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        match (f.first().and_then(|v| v.parse::<f32>().ok()), f.get(1).and_then(|v| v.parse::<f32>().ok())) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => out.push([x, y]),
            _ if n == 0 => continue, // header
            _ => return Err(Error::input(format!("{path}:{}: expected `x,y` numbers, got `{line}`", n + 1))),
        }
    }
    if out.is_empty() {
        return Err(Error::input(format!("{path}: no waypoints (expected lines `x,y`)")));
    }
    Ok(out)
}

/// A running simulation in `D` dimensions (2 or 3).
pub struct Sim<const D: usize> {
    /// The world explored (shared, never modified).
    pub world: Arc<World>,
    /// The configuration of the run.
    pub cfg: SimConfig,
    /// The lidar, built from `cfg.lidar`.
    pub lidar: Lidar,
    /// The occupancy map built from the scans (SPEC §3).
    pub map: OccupancyMap<D>,
    /// The viewpoint statistics built from the scans (SPEC §7).
    pub stats: ViewpointStats<D>,
    /// The robot's current true pose.
    pub pose: Pose,
    /// Simulated time, seconds.
    pub time: f32,
    /// One row per scan taken, in order.
    pub trajectory: Vec<TrajectoryRow>,
    /// Every scan's points (map frame, 3D) and origin, if `keep_scans`.
    pub scans: Vec<Scan<3>>,
    /// Every scan's ranges in beam order (as `Lidar::ranges` returns them), if `keep_scans`.
    pub scan_ranges: Vec<Vec<f32>>,
    /// Points integrated so far (clearing rays of `max_range_clears` included).
    pub points: usize,
    rng: ChaCha8Rng,
    localization: [f32; 2],
    /// The misaligned map frame (`robot.frame_error_deg`), if any.
    frame: Option<crate::robot::FrameError>,
    /// Control steps driven so far in `husky` mode (a scan every `scan_period` of them).
    ticks: u64,
    /// The planning grid (`free_space`), computed on the first `run` and kept: the world
    /// does not change.
    blocked: Option<Arc<Grid<bool, 2>>>,
}

impl<const D: usize> Clone for Sim<D> {
    fn clone(&self) -> Self {
        let Sim {
            world,
            cfg,
            lidar,
            map,
            stats,
            pose,
            time,
            trajectory,
            scans,
            scan_ranges,
            points,
            rng,
            localization,
            frame,
            ticks,
            blocked,
        } = self;
        Sim {
            world: world.clone(),
            cfg: cfg.clone(),
            lidar: lidar.clone(),
            map: map.clone(),
            stats: stats.clone(),
            pose: *pose,
            time: *time,
            trajectory: trajectory.clone(),
            scans: scans.clone(),
            scan_ranges: scan_ranges.clone(),
            points: *points,
            rng: rng.clone(),
            localization: *localization,
            frame: *frame,
            ticks: *ticks,
            blocked: blocked.clone(),
        }
    }

    /// `clone`, reusing the map's and the statistics' storage (an oracle's copies).
    fn clone_from(&mut self, src: &Self) {
        let Sim {
            world,
            cfg,
            lidar,
            map,
            stats,
            pose,
            time,
            trajectory,
            scans,
            scan_ranges,
            points,
            rng,
            localization,
            frame,
            ticks,
            blocked,
        } = src;
        self.world = world.clone();
        self.cfg = cfg.clone();
        self.lidar = lidar.clone();
        self.map.clone_from(map);
        self.stats.clone_from(stats);
        self.pose = *pose;
        self.time = *time;
        self.trajectory.clone_from(trajectory);
        self.scans.clone_from(scans);
        self.scan_ranges.clone_from(scan_ranges);
        self.points = *points;
        self.rng = rng.clone();
        self.localization = *localization;
        self.frame = *frame;
        self.ticks = *ticks;
        self.blocked = blocked.clone();
    }
}

/// Map grid of a world for a dimension: the window (and for 3D the height), origin aligned to
/// the cuboid size so map, ground truth and statistics share one origin (SPEC §4).
pub fn map_spec<const D: usize>(world: &World, map: &MapConfig) -> GridSpec<D> {
    let s3 = world.grid3(map.res, map.height, map.cuboid_size());
    GridSpec::new(std::array::from_fn(|a| s3.origin[a]), s3.res, std::array::from_fn(|a| s3.shape[a]))
}

/// The statistics grid: one cell per cuboid over the map grid.
pub fn stats_spec<const D: usize>(world: &World, map: &MapConfig) -> GridSpec<D> {
    let s3 = world.grid3(map.cuboid_size(), map.height, map.cuboid_size());
    GridSpec::new(std::array::from_fn(|a| s3.origin[a]), s3.res, std::array::from_fn(|a| s3.shape[a]))
}

impl<const D: usize> Sim<D> {
    /// A simulation in `world` (shared: the world never changes).
    pub fn new(world: &Arc<World>, cfg: SimConfig) -> Result<Self> {
        assert!(D == 2 || D == 3);
        if D == 2 && !cfg.lidar.planar {
            return Err(Error::input(format!(
                "lidar `{}` is not planar: 2D simulations need a planar lidar (e.g. planar-360)",
                cfg.lidar.name
            )));
        }
        let localization = cfg.robot.localization_level(cfg.noise)?;
        let map = OccupancyMap::new(map_spec(world, &cfg.map), &cfg.map);
        let stats = ViewpointStats::new(stats_spec(world, &cfg.map), cfg.map.rays_per_task);
        let c = &world.config;
        Ok(Sim {
            world: world.clone(),
            lidar: Lidar::new(cfg.lidar.clone()),
            map,
            stats,
            pose: Pose::new(c.start[0], c.start[1], c.start_yaw),
            time: 0.0,
            trajectory: Vec::new(),
            scans: Vec::new(),
            scan_ranges: Vec::new(),
            points: 0,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            localization,
            frame: crate::robot::FrameError::new(
                cfg.robot.frame_error_deg,
                crate::seeds::frame_error(cfg.seed),
            ),
            ticks: 0,
            blocked: None,
            cfg,
        })
    }

    /// The ground truth on this simulation's map grid: the 3D surface shell, or in 2D its
    /// layer at the lidar height (SPEC §1).
    pub fn ground_truth(&self) -> Grid<u8, D> {
        let s3 = map_spec::<3>(&self.world, &self.cfg.map);
        let data = if D == 3 {
            self.world.ground_truth(&s3).data
        } else {
            self.world.ground_truth_2d(&crate::grid::ground_spec(&s3), self.cfg.lidar.height).data
        };
        Grid { spec: self.map.spec, data }
    }

    /// Take one scan at the current pose and integrate it into the map and the statistics.
    pub fn scan(&mut self) {
        let est = noisy_pose(&self.pose, self.localization, &mut self.rng);
        let est = self.frame.map_or(est, |f| f.apply(&est, self.cfg.lidar.height));
        let seed: u64 = self.rng.random();
        let ranges = timed(Phase::Scan, || self.lidar.ranges(&self.world.scene, &self.pose, seed));
        let scan = timed(Phase::Scan, || self.lidar.place(&ranges, &est, self.cfg.map.ground_filter_z));
        let origin: [f32; D] = std::array::from_fn(|a| scan.origin[a]);
        let points: Vec<ScanPoint<D>> = scan
            .points
            .iter()
            .map(|p| ScanPoint { p: std::array::from_fn(|a| p.p[a]), ground: p.ground })
            .collect();
        self.points += points.len();
        timed(Phase::Map, || self.map.integrate(origin, &points));
        timed(Phase::Stats, || self.stats.integrate(origin, &points));
        self.trajectory.push(TrajectoryRow {
            scan: self.trajectory.len(),
            t: self.time,
            truth: self.pose,
            est,
        });
        if self.cfg.keep_scans {
            self.scans.push(scan);
            self.scan_ranges.push(ranges);
        }
    }

    /// Run a route from the current pose; `progress` is called after each scan with
    /// (scans so far, expected total).
    pub fn run(&mut self, route: &Route, mut progress: impl FnMut(usize, usize)) -> Result<()> {
        let blocked = match &self.blocked {
            Some(b) => b.clone(),
            None => {
                let b = Arc::new(free_space(&self.world, &self.cfg.map, self.cfg.robot.radius));
                self.blocked = Some(b.clone());
                b
            }
        };
        let blocked: &Grid<bool, 2> = &blocked;
        let spec = blocked.spec;
        match route {
            Route::Random(n) => {
                let cells = reachable_cells(blocked, [self.pose.x, self.pose.y])?;
                let goals: Vec<[f32; 2]> = (0..*n)
                    .map(|_| {
                        let c = spec.unlinear(cells[self.rng.random_range(0..cells.len())]);
                        let p = spec.centre(c);
                        [p[0], p[1]]
                    })
                    .collect();
                self.visit(&goals, blocked, &mut progress)
            }
            Route::Waypoints(w) => {
                for (k, p) in w.iter().enumerate() {
                    let free = crate::grid::projection_cell(&spec, *p).is_some_and(|c| !*blocked.get(c));
                    if !free {
                        return Err(Error::input(format!(
                            "waypoint {} ({}, {}) is outside the world or within the robot radius of an obstacle",
                            k + 1,
                            p[0],
                            p[1]
                        )));
                    }
                }
                self.visit(w, blocked, &mut progress)
            }
            Route::Front(id) | Route::Lat(id) => {
                let a = self.world.assets.get(*id).ok_or_else(|| {
                    Error::input(format!(
                        "asset id {id} does not exist (this world has {} assets, ids 0..={})",
                        self.world.assets.len(),
                        self.world.assets.len().saturating_sub(1)
                    ))
                })?;
                let (ax, ay) = (a.placement.x, a.placement.y);
                let (from, to) = if matches!(route, Route::Front(_)) {
                    ([ax - 15.0, ay], [ax - 2.0, ay])
                } else {
                    ([ax - 6.5, ay + 3.0], [ax + 6.5, ay + 3.0])
                };
                self.pose = Pose::new(from[0], from[1], 0.0);
                self.drive_line(from, to, &mut progress);
                Ok(())
            }
        }
    }

    /// Visit goals in order: teleport (one scan per goal) or drive an A* path between them.
    fn visit(
        &mut self,
        goals: &[[f32; 2]],
        blocked: &Grid<bool, 2>,
        progress: &mut impl FnMut(usize, usize),
    ) -> Result<()> {
        let total = goals.len() + 1;
        self.scan();
        progress(1, total);
        for (k, g) in goals.iter().enumerate() {
            match self.cfg.mode {
                Mode::Teleport => self.teleport(*g),
                Mode::Husky => {
                    let spec = blocked.spec;
                    let from = crate::grid::projection_cell(&spec, [self.pose.x, self.pose.y]);
                    let to = crate::grid::projection_cell(&spec, *g);
                    let path = match (from, to) {
                        (Some(a), Some(b)) => planner::astar(blocked, a, b),
                        _ => None,
                    };
                    let Some(path) = path else {
                        return Err(Error::input(format!(
                            "goal {} ({}, {}) is not reachable from ({:.2}, {:.2})",
                            k + 1,
                            g[0],
                            g[1],
                            self.pose.x,
                            self.pose.y
                        )));
                    };
                    let mut pts: Vec<[f32; 2]> = std::iter::once([self.pose.x, self.pose.y])
                        .chain(path.iter().skip(1).map(|&c| {
                            let p = spec.centre(c);
                            [p[0], p[1]]
                        }))
                        .collect();
                    *pts.last_mut().unwrap() = *g;
                    self.drive(pts);
                }
            }
            progress(k + 2, total);
        }
        Ok(())
    }

    /// A straight line: sampled every `teleport_step` (teleport) or driven (husky).
    fn drive_line(&mut self, from: [f32; 2], to: [f32; 2], progress: &mut impl FnMut(usize, usize)) {
        let yaw = (to[1] - from[1]).atan2(to[0] - from[0]);
        match self.cfg.mode {
            Mode::Teleport => {
                let len = ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2)).sqrt();
                let n = (len / self.cfg.robot.teleport_step).round().max(1.0) as usize;
                for k in 0..=n {
                    let t = k as f32 / n as f32;
                    self.pose =
                        Pose::new(from[0] + t * (to[0] - from[0]), from[1] + t * (to[1] - from[1]), yaw);
                    self.time = k as f32 * self.cfg.robot.teleport_step / self.cfg.robot.max_speed;
                    self.scan();
                    progress(k + 1, n + 1);
                }
            }
            Mode::Husky => {
                self.pose = Pose::new(from[0], from[1], yaw);
                self.scan();
                self.drive(vec![from, to]);
                progress(1, 1);
            }
        }
    }

    /// Teleport to `goal` (facing the way from the current position) and take one scan.
    pub fn teleport(&mut self, goal: [f32; 2]) {
        let yaw = (goal[1] - self.pose.y).atan2(goal[0] - self.pose.x);
        self.pose = Pose::new(goal[0], goal[1], yaw);
        self.time += 1.0;
        self.scan();
    }

    /// Follow a path in `husky` mode: kinematics at `control_hz`, a scan every `scan_period`.
    pub fn drive(&mut self, path: Vec<[f32; 2]>) {
        let r = self.cfg.robot.clone();
        let dt = 1.0 / r.control_hz;
        let per_scan = (r.scan_period * r.control_hz).round().max(1.0) as usize;
        let mut pp = PurePursuit::new(path.clone());
        let mut state = HuskyState::at(self.pose);
        let length: f32 = path.windows(2).map(|w| crate::robot::husky::dist(w[0], w[1])).sum();
        // Generous time limit: straight-line time, turns and acceleration, times four.
        let max_steps = ((4.0 * (length / r.max_speed + 10.0)) * r.control_hz) as usize;
        for _ in 0..max_steps {
            let (v, w) = pp.command(&state, &r);
            state.step(v, w, dt, &r);
            self.ticks += 1;
            self.time = self.ticks as f32 * dt;
            self.pose = state.pose;
            if self.ticks.is_multiple_of(per_scan as u64) {
                self.scan();
            }
            if pp.done(&state) && state.v.abs() < 1e-3 {
                break;
            }
        }
    }
}

/// Ground projection per dimension.
pub trait Project {
    /// The ground-plane projection of the map (SPEC §3): a 3D map through its obstacle band, a 2D map
    /// as it is.
    fn project(&self) -> TernaryGrid;
}

impl Project for Sim<3> {
    fn project(&self) -> TernaryGrid {
        TernaryGrid::from_map3(&self.map, &self.cfg.map)
    }
}

impl Project for Sim<2> {
    fn project(&self) -> TernaryGrid {
        TernaryGrid::from_map2(&self.map)
    }
}

/// Linear indices of the free cells reachable from `from` (an error if `from` is blocked).
pub fn reachable_cells(blocked: &Grid<bool, 2>, from: [f32; 2]) -> Result<Vec<usize>> {
    let spec = blocked.spec;
    let reach = crate::grid::projection_cell(&spec, from).map(|c| planner::reachable(blocked, c));
    let cells: Vec<usize> = match &reach {
        Some(r) => (0..spec.len()).filter(|&i| r.data[i]).collect(),
        None => Vec::new(),
    };
    if cells.is_empty() {
        return Err(Error::input(format!(
            "the start pose ({}, {}) is outside the world or inside an obstacle: no free space to sample goals",
            from[0], from[1]
        )));
    }
    Ok(cells)
}

/// Blocked cells for planning with full knowledge of the world: the ground-truth surface in
/// the robot's height band, inflated by the robot radius (the map-based planner is `policy`'s).
pub fn free_space(world: &World, map: &MapConfig, radius: f32) -> Grid<bool, 2> {
    let s2: GridSpec<2> = map_spec(world, map);
    let k0 = (map.band_min / map.res).floor();
    let k1 = (map.robot_height / map.res).ceil();
    let band = GridSpec::new(
        [s2.origin[0], s2.origin[1], k0 * map.res],
        map.res,
        [s2.shape[0], s2.shape[1], (k1 - k0).max(1.0) as usize],
    );
    let gt = world.ground_truth(&band);
    let nz = band.shape[2];
    let occ = Grid::from_fn(s2, |c| {
        if gt.data[c * nz..(c + 1) * nz].iter().any(|&v| v != 0) {
            crate::grid::Cell::Occupied
        } else {
            crate::grid::Cell::Free
        }
    });
    let mut blocked = occ.inflate(radius);
    // The border ring: the walls.
    let [nx, ny] = s2.shape;
    let ring = (radius / map.res).ceil() as usize;
    for i in 0..nx {
        for j in 0..ny {
            if i < ring || j < ring || i + ring >= nx || j + ring >= ny {
                *blocked.get_mut([i, j]) = true;
            }
        }
    }
    blocked
}

/// The optional `--config` file of `simulate` / `map`: map and robot constants.
#[derive(Clone, Debug, Default, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimFile {
    /// Map and sensor-model constants (`[map]`; defaults where absent).
    #[serde(default)]
    pub map: MapConfig,
    /// Robot constants (`[robot]`; defaults where absent).
    #[serde(default)]
    pub robot: RobotConfig,
}

impl crate::config::Validate for SimFile {
    fn validate(&self, f: &str) -> Result<()> {
        self.map.validate(f)?;
        self.robot.validate(f)
    }
}

/// Random poses in the free space reachable from the world's start (teleport goals), seeded.
pub fn random_poses(
    world: &World,
    map: &MapConfig,
    robot: &RobotConfig,
    n: usize,
    seed: u64,
) -> Result<Vec<Pose>> {
    let blocked = free_space(world, map, robot.radius);
    let spec = blocked.spec;
    let cells = reachable_cells(&blocked, world.config.start)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok((0..n)
        .map(|_| {
            let c = spec.centre(spec.unlinear(cells[rng.random_range(0..cells.len())]));
            Pose::new(c[0], c[1], rng.random_range(0.0..std::f32::consts::TAU))
        })
        .collect())
}

//! The experiments of the viewpoint study: the plan of a config, and one experiment run into
//! its region-of-interest cuboids.

use super::*;

fn snap(world: &World, map: &MapConfig, robot: &RobotConfig, route: &[[f32; 2]]) -> Result<Vec<[f32; 2]>> {
    let blocked = free_space(world, map, robot.radius);
    let cells = reachable_cells(&blocked, world.config.start)?;
    let spec = blocked.spec;
    Ok(route
        .iter()
        .map(|p| {
            let best = cells
                .iter()
                .map(|&c| spec.centre(spec.unlinear(c)))
                .min_by(|a, b| {
                    let da = (a[0] - p[0]).powi(2) + (a[1] - p[1]).powi(2);
                    let db = (b[0] - p[0]).powi(2) + (b[1] - p[1]).powi(2);
                    da.total_cmp(&db)
                })
                .unwrap();
            [best[0], best[1]]
        })
        .collect())
}

/// One planned experiment.
#[derive(Clone, Debug)]
pub(super) struct Plan {
    pub(super) kind: &'static str,
    pub(super) world: String,
    pub(super) noise: usize,
    pub(super) route: Route,
    pub(super) mode: Mode,
    pub(super) seed: u64,
}

/// Run one experiment and return its region-of-interest cuboids (the map is 3 m tall, so
/// every layer belongs to it).
pub(super) fn experiment(id: usize, plan: &Plan, q: &QualityConfig, dims: usize) -> Result<Vec<Row>> {
    if dims == 2 { experiment_d::<2>(id, plan, q) } else { experiment_d::<3>(id, plan, q) }
}

fn experiment_d<const D: usize>(id: usize, plan: &Plan, q: &QualityConfig) -> Result<Vec<Row>> {
    let Plan { kind, world: name, noise, route, mode, seed } = plan.clone();
    let (wc, _) = config::load::<WorldConfig>("worlds", &name)?;
    let w = std::sync::Arc::new(World::build(&wc, None)?);
    let map = MapConfig { height: 3.0, ..MapConfig::default() };
    let robot = RobotConfig::default();
    let route = match route {
        Route::Waypoints(p) => Route::Waypoints(snap(&w, &map, &robot, &p)?),
        r => r,
    };
    let lidar = if D == 3 { "os1-16" } else { "planar-360" };
    let sc = SimConfig {
        lidar: config::load::<LidarConfig>("lidars", lidar)?.0,
        map: map.clone(),
        robot,
        noise,
        mode,
        seed,
        keep_scans: false,
    };
    let mut sim = Sim::<D>::new(&w, sc)?;
    sim.run(&route, |_, _| {})?;
    let rec = sim.map.to_grid();
    let gtu = sim.ground_truth();
    let gt = Grid { spec: rec.spec, data: gtu.data.iter().map(|&v| v as f32).collect() };
    let n = map.cuboid;
    let shape = [n; D];
    let c = CuboidShape { shape: &shape, res: decimal_f64(map.res) };
    let sspec = sim.stats.spec;
    let roi = Roi::new(&sspec);
    let mut rows = Vec::new();
    for ci in 0..sspec.len() {
        let idx = sspec.unlinear(ci);
        if !roi.contains(&idx) {
            continue;
        }
        let (r, g) = (quality::extract(&rec, idx, n), quality::extract(&gt, idx, n));
        let occ = g.iter().any(|&v| v > 0.5);
        let observed = quality::is_observed(&r, q.observed_delta);
        let s = sim.stats.get(ci);
        let r_min = if s.r_min.is_finite() { s.r_min as f64 } else { sim.cfg.lidar.max_range as f64 };
        let quality = if occ { quality::ahd(&r, &g, c, q) } else { quality::l1(&r) };
        let k = if D == 3 { idx[2] } else { 0 };
        rows.push(Row {
            experiment: id,
            kind,
            world: name.clone(),
            world_type: w.config.asset.name(),
            noise,
            index: [idx[0], idx[1], k],
            z: if D == 3 {
                (k as f64 + 0.5) * decimal_f64(map.cuboid_size())
            } else {
                sim.cfg.lidar.height as f64
            },
            occ,
            observed,
            stats: [s.n_obs as f64, r_min, s.n_omega as f64, s.sigma_theta as f64],
            quality,
        });
    }
    Ok(rows)
}

/// The experiments of a config: WAYPOINTS (husky) then RANDOM (teleport), each world × noise.
pub(super) fn plan(cfg: &StudyViewpointsConfig) -> Vec<Plan> {
    let mut plan: Vec<Plan> = Vec::new();
    for w in &cfg.waypoints.worlds {
        for &noise in &cfg.waypoints.noise {
            plan.push(Plan {
                kind: "waypoints",
                world: w.clone(),
                noise,
                route: Route::Waypoints(cfg.waypoints.route.clone()),
                mode: Mode::Husky,
                seed: cfg.waypoints.seed,
            });
        }
    }
    for w in &cfg.random.worlds {
        for &noise in &cfg.random.noise {
            plan.push(Plan {
                kind: "random",
                world: w.clone(),
                noise,
                route: Route::Random(cfg.random.goals),
                mode: Mode::Teleport,
                seed: cfg.random.seed,
            });
        }
    }
    plan
}

//! `sylva bench sim`: end-to-end scan throughput (ray casting + noise + map + statistics).

use crate::config;
use crate::error::Result;
use crate::grid::{MapConfig, OccupancyMap, ScanPoint};
use crate::robot::{planner, Pose, RobotConfig};
use crate::sensor::{Lidar, LidarConfig};
use crate::sim::{free_space, map_spec, stats_spec};
use crate::stats::ViewpointStats;
use crate::world::{World, WorldConfig};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Throughput figures (scans per second) and the setting they were measured in.
#[derive(Debug, serde::Serialize)]
pub struct SimBench {
    pub scans_per_s_3d: f64,
    pub scans_per_s_2d: f64,
    pub threads: usize,
    pub world: String,
    pub scans_3d: usize,
    pub scans_2d: usize,
    pub rays_per_scan_3d: usize,
    pub rays_per_scan_2d: usize,
    /// Share of the 3D time spent in ray casting + noise (the rest: map + statistics).
    pub cast_share_3d: f64,
    pub map_mb_3d: f64,
}

/// Random reachable poses in `world` (teleport goals), seeded.
pub fn random_poses(world: &World, map: &MapConfig, robot: &RobotConfig, n: usize, seed: u64) -> Vec<Pose> {
    let blocked = free_space(world, map, robot.radius);
    let spec = blocked.spec;
    let start = crate::grid::projection_cell(&spec, world.config.start).expect("start inside the world");
    let reach = planner::reachable(&blocked, start);
    let cells: Vec<usize> = (0..spec.len()).filter(|&i| reach.data[i]).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let c = spec.centre(spec.unlinear(cells[rng.random_range(0..cells.len())]));
            Pose::new(c[0], c[1], rng.random_range(0.0..std::f32::consts::TAU))
        })
        .collect()
}

fn run<const D: usize>(world: &World, lidar: &Lidar, map_cfg: &MapConfig, poses: &[Pose]) -> (f64, f64, f64) {
    let mut map = OccupancyMap::<D>::new(map_spec(world, map_cfg), map_cfg);
    let mut stats = ViewpointStats::<D>::new(stats_spec(world, map_cfg), map_cfg.rays_per_task);
    let mut cast = 0.0;
    let t0 = Instant::now();
    for (k, pose) in poses.iter().enumerate() {
        let tc = Instant::now();
        let scan = lidar.scan3(&world.scene, pose, pose, k as u64, map_cfg.ground_filter_z);
        cast += tc.elapsed().as_secs_f64();
        let origin: [f32; D] = std::array::from_fn(|a| scan.origin[a]);
        let pts: Vec<ScanPoint<D>> =
            scan.points.iter().map(|p| ScanPoint { p: std::array::from_fn(|a| p.p[a]), ground: D == 3 && p.ground }).collect();
        map.integrate(origin, &pts);
        stats.integrate(origin, &pts);
    }
    let total = t0.elapsed().as_secs_f64();
    (poses.len() as f64 / total, cast / total, map.heap_bytes() as f64 / 1e6)
}

/// Measure on `world` (a preset name or path) with the default lidars and map.
pub fn bench_sim(world: &str, scans_3d: usize, scans_2d: usize) -> Result<SimBench> {
    let (wc, _) = config::load::<WorldConfig>("worlds", world)?;
    let w = World::build(&wc, None)?;
    let map_cfg = MapConfig::default();
    let robot = RobotConfig::default();
    let l3 = Lidar::new(config::load::<LidarConfig>("lidars", "os1-16")?.0);
    let l2 = Lidar::new(config::load::<LidarConfig>("lidars", "planar-360")?.0);
    let p3 = random_poses(&w, &map_cfg, &robot, scans_3d, 3);
    let p2 = random_poses(&w, &map_cfg, &robot, scans_2d, 2);
    // Warm-up (page faults of the fresh grids, rayon start-up) is part of neither figure.
    run::<3>(&w, &l3, &map_cfg, &p3[..p3.len().min(5)]);
    let (s3, cast3, mb) = run::<3>(&w, &l3, &map_cfg, &p3);
    let (s2, _, _) = run::<2>(&w, &l2, &map_cfg, &p2);
    Ok(SimBench {
        scans_per_s_3d: s3,
        scans_per_s_2d: s2,
        threads: rayon::current_num_threads(),
        world: world.to_string(),
        scans_3d,
        scans_2d,
        rays_per_scan_3d: l3.beams(),
        rays_per_scan_2d: l2.beams(),
        cast_share_3d: cast3,
        map_mb_3d: mb,
    })
}

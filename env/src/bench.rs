//! `sylva bench sim`: end-to-end scan throughput (ray casting + noise + map + statistics).

use crate::config;
use crate::error::Result;
use crate::grid::{MapConfig, OccupancyMap, ScanPoint};
use crate::robot::{Pose, RobotConfig};
use crate::sensor::{Lidar, LidarConfig};
use crate::sim::{free_space, map_spec, reachable_cells, stats_spec};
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
    /// Where a 3D scan's time goes, milliseconds: ray casting + noise, map, statistics.
    pub cast_ms_3d: f64,
    pub map_ms_3d: f64,
    pub stats_ms_3d: f64,
    /// 3D throughput when the scans come from a driven path (a scan every 0.1 m) instead of
    /// random teleports: consecutive scans share most voxels, so the map stays in cache.
    pub scans_per_s_3d_driving: f64,
    /// Bytes of the 3D map (60 × 60 × 6 m at 0.1 m), MB.
    pub map_mb_3d: f64,
}

/// Per-scan timings of one run.
struct Timing {
    scans_per_s: f64,
    cast_ms: f64,
    map_ms: f64,
    stats_ms: f64,
    map_mb: f64,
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

fn run<const D: usize>(world: &World, lidar: &Lidar, map_cfg: &MapConfig, poses: &[Pose]) -> Timing {
    let mut map = OccupancyMap::<D>::new(map_spec(world, map_cfg), map_cfg);
    let mut stats = ViewpointStats::<D>::new(stats_spec(world, map_cfg), map_cfg.rays_per_task);
    let (mut cast, mut mapping, mut stat) = (0.0, 0.0, 0.0);
    let t0 = Instant::now();
    for (k, pose) in poses.iter().enumerate() {
        let tc = Instant::now();
        let scan = lidar.scan3(&world.scene, pose, pose, k as u64, map_cfg.ground_filter_z);
        cast += tc.elapsed().as_secs_f64();
        let origin: [f32; D] = std::array::from_fn(|a| scan.origin[a]);
        let pts: Vec<ScanPoint<D>> = scan
            .points
            .iter()
            .map(|p| ScanPoint { p: std::array::from_fn(|a| p.p[a]), ground: D == 3 && p.ground })
            .collect();
        let tm = Instant::now();
        map.integrate(origin, &pts);
        mapping += tm.elapsed().as_secs_f64();
        let ts = Instant::now();
        stats.integrate(origin, &pts);
        stat += ts.elapsed().as_secs_f64();
    }
    let total = t0.elapsed().as_secs_f64();
    let ms = |v: f64| 1e3 * v / poses.len() as f64;
    Timing {
        scans_per_s: poses.len() as f64 / total,
        cast_ms: ms(cast),
        map_ms: ms(mapping),
        stats_ms: ms(stat),
        map_mb: map.heap_bytes() as f64 / 1e6,
    }
}

/// Measure on `world` (a preset name or path) with the default lidars and map.
pub fn bench_sim(world: &str, scans_3d: usize, scans_2d: usize) -> Result<SimBench> {
    let (wc, _) = config::load::<WorldConfig>("worlds", world)?;
    let w = World::build(&wc, None)?;
    let map_cfg = MapConfig::default();
    let robot = RobotConfig::default();
    let l3 = Lidar::new(config::load::<LidarConfig>("lidars", "os1-16")?.0);
    let l2 = Lidar::new(config::load::<LidarConfig>("lidars", "planar-360")?.0);
    let p3 = random_poses(&w, &map_cfg, &robot, scans_3d.max(2), 3)?;
    let p2 = random_poses(&w, &map_cfg, &robot, scans_2d, 2)?;
    // A driven path: straight legs between random goals, a pose every 0.1 m (1 m/s, 10 Hz).
    let mut driving = Vec::with_capacity(scans_3d);
    for leg in p3.windows(2) {
        let (a, b) = (leg[0], leg[1]);
        let len = (b.x - a.x).hypot(b.y - a.y);
        let yaw = (b.y - a.y).atan2(b.x - a.x);
        for k in 0..(len / 0.1) as usize {
            let t = k as f32 * 0.1 / len;
            driving.push(Pose::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), yaw));
        }
        if driving.len() >= scans_3d {
            break;
        }
    }
    driving.truncate(scans_3d);
    // Warm-up (page faults of the fresh grids, rayon start-up) is part of no figure.
    run::<3>(&w, &l3, &map_cfg, &p3[..p3.len().min(5)]);
    let t3 = run::<3>(&w, &l3, &map_cfg, &p3);
    let td = run::<3>(&w, &l3, &map_cfg, &driving);
    let t2 = run::<2>(&w, &l2, &map_cfg, &p2);
    Ok(SimBench {
        scans_per_s_3d: t3.scans_per_s,
        scans_per_s_2d: t2.scans_per_s,
        threads: rayon::current_num_threads(),
        world: world.to_string(),
        scans_3d,
        scans_2d,
        rays_per_scan_3d: l3.beams(),
        rays_per_scan_2d: l2.beams(),
        cast_ms_3d: t3.cast_ms,
        map_ms_3d: t3.map_ms,
        stats_ms_3d: t3.stats_ms,
        scans_per_s_3d_driving: td.scans_per_s,
        map_mb_3d: t3.map_mb,
    })
}

//! `sylva bench sim`: end-to-end scan throughput (ray casting + noise + map + statistics).

use sylva_env::config;
use sylva_env::error::Result;
use sylva_env::grid::{MapConfig, OccupancyMap, ScanPoint};
use sylva_env::rl::N_ACTIONS;
use sylva_env::robot::{Pose, RobotConfig};
use sylva_env::sensor::{Lidar, LidarConfig};
use sylva_env::sim::{map_spec, random_poses, stats_spec};
use sylva_env::stats::ViewpointStats;
use sylva_env::world::{World, WorldConfig};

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
    let w = std::sync::Arc::new(World::build(&wc, None)?);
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

/// `sylva bench predictor`: heatmap inference cost per ground cuboid, amortized over a drive.
#[derive(Debug, serde::Serialize)]
pub struct PredictorBench {
    /// Mean µs per recomputed cuboid over all incremental updates (a scan every 0.1 m).
    pub heatmap_us_per_cuboid: f64,
    /// Mean µs per table lookup alone.
    pub table_us: f64,
    pub cuboids_recomputed: usize,
    pub scans: usize,
}

pub fn bench_predictor(predictor: &std::path::Path, scans: usize) -> Result<PredictorBench> {
    use sylva_env::predictor::{Heatmap, Predictor};
    let p = Predictor::load(predictor)?;
    let (wc, _) = config::load::<WorldConfig>("worlds", "tree-sparse-1")?;
    let w = std::sync::Arc::new(World::build(&wc, None)?);
    let map_cfg = MapConfig { height: 3.0, ..MapConfig::default() };
    let lidar = Lidar::new(config::load::<LidarConfig>("lidars", "os1-16")?.0);
    let mut map = OccupancyMap::<3>::new(map_spec(&w, &map_cfg), &map_cfg);
    map.track_above(map_cfg.cuboid, map_cfg.display_threshold);
    let mut stats = ViewpointStats::<3>::new(stats_spec(&w, &map_cfg), map_cfg.rays_per_task);
    let mut heat = Heatmap::new(&stats.spec);
    let goals = random_poses(&w, &map_cfg, &RobotConfig::default(), 2 + scans / 100, 5)?;
    let mut poses = Vec::new();
    for leg in goals.windows(2) {
        let (a, b) = (leg[0], leg[1]);
        let len = (b.x - a.x).hypot(b.y - a.y);
        for k in 0..(len / 0.1) as usize {
            let t = k as f32 * 0.1 / len;
            poses.push(Pose::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), 0.0));
        }
    }
    poses.truncate(scans);
    let (mut secs, mut n) = (0.0, 0usize);
    for (k, pose) in poses.iter().enumerate() {
        let s = lidar.scan3(&w.scene, pose, pose, k as u64, map_cfg.ground_filter_z);
        map.integrate(s.origin, &s.points);
        stats.integrate(s.origin, &s.points);
        let t = Instant::now();
        n += heat.update(&p, &stats, &map, map_cfg.display_threshold, lidar.config.max_range);
        secs += t.elapsed().as_secs_f64();
    }
    let cells: Vec<sylva_env::stats::CellStats> =
        (0..stats.spec.len()).map(|i| stats.get(i)).filter(|s| s.n_obs > 0).collect();
    let t = Instant::now();
    let mut sink = 0.0f32;
    for _ in 0..20 {
        for s in &cells {
            sink += p.quality(s, false, 20.0);
        }
    }
    std::hint::black_box(sink);
    let table_us = 1e6 * t.elapsed().as_secs_f64() / (20 * cells.len().max(1)) as f64;
    Ok(PredictorBench {
        heatmap_us_per_cuboid: 1e6 * secs / n.max(1) as f64,
        table_us,
        cuboids_recomputed: n,
        scans: poses.len(),
    })
}

/// `sylva bench nbv`: the time of one goal decision (costmap, distances and the policy: for
/// the one-step NBV policies the visibility and gains of every candidate within the search
/// range; for `nbt-<stat>` and `rh-nbv` a replanning one, tree and gains) in a tree world
/// after a few goals.
#[derive(Debug, serde::Serialize)]
pub struct NbvBench {
    /// Median over `repeats` decisions of the first policy timed, milliseconds.
    pub decision_ms: f64,
    /// The same for every policy timed, by name.
    pub per_policy_ms: std::collections::BTreeMap<String, f64>,
    /// Candidates (tree nodes for the tree planners) of the first policy timed.
    pub candidates: usize,
    /// Mean cuboids visible from a candidate.
    pub visible_per_candidate: f64,
    pub threads: usize,
    pub world: String,
}

pub fn bench_nbv(
    world_name: &str,
    repeats: usize,
    kinds: &[sylva_env::goal::PolicyKind],
) -> Result<NbvBench> {
    use sylva_env::explore::PlanningState;
    use sylva_env::goal::{self, NbvConfig};
    use sylva_env::sim::{Project, Sim, SimConfig};
    let (wc, _) = config::load::<WorldConfig>("worlds", world_name)?;
    let w = std::sync::Arc::new(World::build(&wc, None)?);
    let map = MapConfig { height: 3.0, ..MapConfig::default() };
    let cfg = NbvConfig::default();
    let sc = SimConfig {
        lidar: config::load::<LidarConfig>("lidars", "os1-16")?.0,
        map: map.clone(),
        robot: RobotConfig::default(),
        noise: 0,
        mode: sylva_env::robot::Mode::Teleport,
        seed: 3,
        keep_scans: false,
    };
    let mut sim = Sim::<3>::new(&w, sc)?;
    sim.map.track_above(map.cuboid, cfg.occupied_threshold);
    // A few scans around the start so that the search disc is mostly known.
    sim.scan();
    for g in [[4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [-4.0, 0.0], [0.0, -4.0]] {
        sim.teleport(g);
    }
    sim.teleport([0.0, 0.0]);
    let predictor = sylva_env::predictor::Predictor::builtin(3);
    let proj = sim.project();
    let mut per_policy_ms = std::collections::BTreeMap::new();
    let mut candidates = 0;
    for &kind in kinds {
        let mut times = Vec::new();
        for r in 0..repeats.max(1) {
            // A fresh policy: the tree planners replan.
            let mut policy = goal::make::<3>(kind, r as u64);
            let t = Instant::now();
            let plan = PlanningState::new(&sim, &proj, &cfg).expect("the start is inside the grid");
            let view = plan.view(&sim, &cfg, Some(&predictor));
            let d = policy.choose(&view);
            times.push(1e3 * t.elapsed().as_secs_f64());
            if kind == kinds[0] {
                candidates = d.map_or(0, |d| d.candidates);
            }
        }
        times.sort_by(f64::total_cmp);
        per_policy_ms.insert(kind.name().to_string(), times[times.len() / 2]);
    }
    let plan = PlanningState::new(&sim, &proj, &cfg).expect("inside");
    let view = plan.view(&sim, &cfg, None);
    let cands = goal::nbv::candidates(&view);
    let mut visible = 0usize;
    let blockers = goal::nbv::blocker_cells(&sim.map, &sim.stats.spec, cfg.occupied_threshold);
    let tq = OccupancyMap::<3>::quantize(cfg.occupied_threshold);
    for &i in &cands {
        let c = view.costmap.spec.centre(view.costmap.spec.unlinear(i));
        let o = [c[0], c[1], sim.cfg.lidar.height];
        goal::nbv::for_each_visible(&sim.map, &sim.stats.spec, o, cfg.sensor_range, tq, &blockers, |_, _| {
            visible += 1
        });
    }
    Ok(NbvBench {
        decision_ms: per_policy_ms[kinds[0].name()],
        per_policy_ms,
        candidates,
        visible_per_candidate: visible as f64 / cands.len().max(1) as f64,
        threads: rayon::current_num_threads(),
        world: world_name.to_string(),
    })
}

/// `sylva bench env`: vectorised env steps per second under random allowed actions (episodes
/// reset automatically, their resets counted in the time).
#[derive(Debug, serde::Serialize)]
pub struct EnvBench {
    pub steps_per_s: f64,
    pub task: String,
    pub envs: usize,
    pub threads: usize,
    pub steps: usize,
    /// Episodes that ended during the measured steps.
    pub episodes_ended: usize,
    /// Mean scans per env step.
    pub scans_per_step: f64,
    /// Mean rays per scan that the 2D map walk left out as crossing settled free space only
    /// (0 in 3D).
    pub rays_culled_per_scan: f64,
}

pub fn bench_env(task: &str, envs: usize, steps: usize, seed: u64) -> Result<EnvBench> {
    use rand::{RngExt, SeedableRng};
    use sylva_env::rl::{AnyEnv, AutoReset, TaskShared, VecEnv};
    let (cfg, _) = sylva_env::rl::load(task)?;
    let shared = TaskShared::new(cfg)?;
    let list = (0..envs).map(|_| AnyEnv::new(shared.clone())).collect::<Result<Vec<_>>>()?;
    let mut venv = VecEnv::new(list, AutoReset::NextStep)?;
    let mut masks: Vec<[bool; N_ACTIONS]> = venv.reset(seed)?.iter().map(|i| i.action_mask).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut act = |masks: &[[bool; N_ACTIONS]]| -> Vec<usize> {
        masks
            .iter()
            .map(|m| {
                let ok: Vec<usize> = (0..N_ACTIONS).filter(|&a| m[a]).collect();
                ok[rng.random_range(0..ok.len())]
            })
            .collect()
    };
    // Scans of each env's current episode, and rays its map walk left out.
    let scans = |v: &VecEnv<AnyEnv>| -> Vec<(usize, u64)> {
        v.envs
            .iter()
            .map(|e| match e {
                AnyEnv::D2(x) => {
                    x.episode().map_or((0, 0), |e| (e.sim().trajectory.len(), e.map().rays_culled()))
                }
                AnyEnv::D3(x) => {
                    x.episode().map_or((0, 0), |e| (e.sim().trajectory.len(), e.map().rays_culled()))
                }
            })
            .collect()
    };
    // Warm-up: a few steps (first allocations, caches).
    for _ in 0..5 {
        let s = venv.step(&act(&masks))?;
        masks = s.infos.iter().map(|i| i.action_mask).collect();
    }
    let rounds = steps.div_ceil(envs).max(1);
    let (mut ended, mut scanned, mut culled) = (0usize, 0usize, 0u64);
    let t = Instant::now();
    for _ in 0..rounds {
        let before = scans(&venv);
        let s = venv.step(&act(&masks))?;
        // A reset episode's scans are all new (its first scan belongs to the reset).
        for (&(a, ca), &(b, cb)) in scans(&venv).iter().zip(&before) {
            let reset = a < b;
            scanned += if reset { a } else { a - b };
            culled += if reset { ca } else { ca - cb };
        }
        ended += s.terminated.iter().zip(&s.truncated).filter(|(a, b)| **a || **b).count();
        masks = s.infos.iter().map(|i| i.action_mask).collect();
    }
    let secs = t.elapsed().as_secs_f64();
    let n = rounds * envs;
    Ok(EnvBench {
        steps_per_s: n as f64 / secs,
        task: task.to_string(),
        envs,
        threads: rayon::current_num_threads(),
        steps: n,
        episodes_ended: ended,
        scans_per_step: scanned as f64 / n as f64,
        rays_culled_per_scan: culled as f64 / scanned.max(1) as f64,
    })
}

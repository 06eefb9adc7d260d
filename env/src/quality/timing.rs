//! Timing of the metrics (`sylva bench metrics`, and the metric study's Table 4.7).

use crate::config;
use crate::error::Result;
use crate::grid::{MapConfig, OccupancyMap};
use crate::robot::RobotConfig;
use crate::sensor::{Lidar, LidarConfig};
use crate::sim::{map_spec, random_poses};
use crate::world::{World, WorldConfig};
use std::time::Instant;

/// `sylva bench metrics`: per-cuboid microseconds of each metric, and a whole-map evaluation.
#[derive(Debug, serde::Serialize)]
pub struct MetricsBench {
    /// COV, microseconds per cuboid.
    pub cov_us: f64,
    /// ACC, microseconds per cuboid.
    pub acc_us: f64,
    /// AHD, microseconds per cuboid.
    pub ahd_us: f64,
    /// KAP, microseconds per cuboid.
    pub kap_us: f64,
    /// DKL, microseconds per cuboid.
    pub dkl_us: f64,
    /// WD_occ batched over SIMD lanes (`wd_occ_many`), microseconds per cuboid.
    pub wd_occ_us: f64,
    /// WD_occ one cuboid at a time (no batching over SIMD lanes).
    pub wd_occ_single_us: f64,
    /// L1, microseconds per cuboid.
    pub l1_us: f64,
    /// Seconds to evaluate every cuboid of a 60 × 60 × 3 m region at 0.1 m (10 800 cuboids).
    pub map_eval_s: f64,
    /// Seconds to rasterize the world's ground truth on that grid (SPEC §1), on the pool.
    pub ground_truth_s: f64,
    /// Cuboids each metric was timed on.
    pub cuboids: usize,
    /// Mean Sinkhorn iterations per WD_occ.
    pub wd_iterations: f64,
    /// Threads of the rayon pool the map evaluation ran on.
    pub threads: usize,
}

/// Time the metrics on `n_cuboids` observed U_occ cuboids of a simulated tree-world map (one
/// thread per metric call; the map evaluation uses the pool).
pub fn bench_metrics(n_cuboids: usize) -> Result<MetricsBench> {
    use crate::quality::{self, CuboidShape, QualityConfig};
    let (wc, _) = config::load::<WorldConfig>("worlds", "tree-dense-1")?;
    let w = std::sync::Arc::new(World::build(&wc, None)?);
    let map_cfg = MapConfig { height: 3.0, ..MapConfig::default() };
    let lidar = Lidar::new(config::load::<LidarConfig>("lidars", "os1-16")?.0);
    let spec = map_spec::<3>(&w, &map_cfg);
    let mut map = OccupancyMap::<3>::new(spec, &map_cfg);
    for (k, p) in random_poses(&w, &map_cfg, &RobotConfig::default(), 40, 9)?.iter().enumerate() {
        let s = lidar.scan3(&w.scene, p, p, k as u64, map_cfg.ground_filter_z);
        map.integrate(s.origin, &s.points);
    }
    let rec = map.to_grid();
    let t = Instant::now();
    let gtu = w.ground_truth(&spec);
    let ground_truth_s = t.elapsed().as_secs_f64();
    let gt = crate::grid::Grid { spec, data: gtu.data.iter().map(|&v| v as f32).collect() };
    let cfg = QualityConfig::default();
    let n = map_cfg.cuboid;
    let t = Instant::now();
    let all = quality::evaluate(&rec, &gt, n, &cfg, |_| true);
    let map_eval_s = t.elapsed().as_secs_f64();
    // Observed occupied cuboids, repeated to n_cuboids.
    let occ: Vec<[usize; 3]> = all
        .iter()
        .filter(|c| c.observed && c.set == quality::Set::Occ)
        .map(|c| [c.index[0], c.index[1], c.index[2]])
        .collect();
    if occ.is_empty() {
        return Err(crate::Error::input("bench metrics: no observed occupied cuboid"));
    }
    let pairs: Vec<(Vec<f32>, Vec<f32>)> = (0..n_cuboids)
        .map(|i| {
            let idx = occ[i % occ.len()];
            (quality::extract(&rec, idx, n), quality::extract(&gt, idx, n))
        })
        .collect();
    let shape = [n; 3];
    let c = CuboidShape { shape: &shape, res: map_cfg.res as f64 };
    let time = |f: &dyn Fn(&[f32], &[f32]) -> f64| {
        let t = Instant::now();
        let mut sink = 0.0;
        for (r, g) in &pairs {
            sink += f(r, g);
        }
        std::hint::black_box(sink);
        1e6 * t.elapsed().as_secs_f64() / pairs.len() as f64
    };
    let mut iters = 0usize;
    for (r, g) in &pairs {
        let a = quality::wd::occ_histogram(r, cfg.sinkhorn.eps);
        let b = quality::wd::occ_histogram(g, cfg.sinkhorn.eps);
        iters += quality::wd::sinkhorn_separable(&a, &b, &shape, &cfg.sinkhorn).1;
    }
    Ok(MetricsBench {
        cov_us: {
            time(&|r, g| quality::acc(r, g, c, &cfg)); // warm-up
            time(&|r, g| quality::cov(r, g, c, &cfg))
        },
        acc_us: time(&|r, g| quality::acc(r, g, c, &cfg)),
        ahd_us: time(&|r, g| quality::ahd(r, g, c, &cfg)),
        kap_us: time(&|r, g| quality::kap(r, g, &cfg)),
        dkl_us: time(&|r, g| quality::dkl(r, g, &cfg)),
        wd_occ_us: {
            let refs: Vec<(&[f32], &[f32])> =
                pairs.iter().map(|(r, g)| (r.as_slice(), g.as_slice())).collect();
            let t = Instant::now();
            std::hint::black_box(quality::wd_occ_many(&refs, c, &cfg));
            1e6 * t.elapsed().as_secs_f64() / pairs.len() as f64
        },
        wd_occ_single_us: time(&|r, g| quality::wd_occ(r, g, c, &cfg)),
        l1_us: time(&|r, _| quality::l1(r)),
        map_eval_s,
        ground_truth_s,
        cuboids: pairs.len(),
        wd_iterations: iters as f64 / pairs.len() as f64,
        threads: rayon::current_num_threads(),
    })
}

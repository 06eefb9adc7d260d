//! Whole simulations: FRONT vs LAT (thesis Fig 5.1), determinism across thread counts, husky
//! mode kinematics.

use sylva_env::config;
use sylva_env::grid::MapConfig;
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig};
use sylva_env::stats::observed_means;
use sylva_env::world::{World, WorldConfig};

fn world(name: &str) -> std::sync::Arc<World> {
    std::sync::Arc::new(World::build(&config::load::<WorldConfig>("worlds", name).unwrap().0, None).unwrap())
}

fn cfg(lidar: &str, mode: Mode, noise: usize, seed: u64) -> SimConfig {
    SimConfig {
        lidar: config::load::<LidarConfig>("lidars", lidar).unwrap().0,
        map: MapConfig::default(),
        robot: RobotConfig::default(),
        noise,
        mode,
        seed,
        keep_scans: false,
    }
}

/// Means of (n_obs, n_Ω, σ_θ) over the asset's observed cuboids, and their count.
fn asset_stats(w: &std::sync::Arc<World>, route: Route) -> ([f64; 3], usize) {
    let mut sim = Sim::<3>::new(w, cfg("os1-16", Mode::Teleport, 0, 1)).unwrap();
    sim.run(&route, |_, _| {}).unwrap();
    let gt = w.ground_truth(&sim.map.spec);
    observed_means(&sim.stats.occupied_cells(&gt))
}

#[test]
fn lat_sees_the_cross_from_more_directions_than_front() {
    let w = world("cross-single");
    let (front, nf) = asset_stats(&w, Route::Front(0));
    let (lat, nl) = asset_stats(&w, Route::Lat(0));
    eprintln!("observed asset cuboids: FRONT {nf}, LAT {nl}");
    assert!(nf >= 4 && nl >= 4);
    eprintln!("FRONT n_obs {:.1} n_omega {:.2} sigma {:.3}", front[0], front[1], front[2]);
    eprintln!("LAT   n_obs {:.1} n_omega {:.2} sigma {:.3}", lat[0], lat[1], lat[2]);
    assert!(lat[1] > front[1] * 1.5, "n_omega: LAT {} vs FRONT {}", lat[1], front[1]);
    assert!(lat[2] > front[2] * 1.5, "sigma_theta: LAT {} vs FRONT {}", lat[2], front[2]);
    let ratio = lat[0] / front[0];
    assert!((0.6..=1.67).contains(&ratio), "n_obs similar: ratio {ratio}");
}

/// The bits of a finished simulation's map and statistics.
fn fingerprint<const D: usize>(w: &std::sync::Arc<World>, lidar: &str, mode: Mode) -> (Vec<u32>, Vec<u32>) {
    let mut sim = Sim::<D>::new(w, cfg(lidar, mode, 2, 5)).unwrap();
    sim.run(&Route::Random(4), |_, _| {}).unwrap();
    let st: Vec<u32> = (0..sim.stats.spec.len())
        .flat_map(|i| {
            let s = sim.stats.get(i);
            [s.n_obs, s.n_omega, s.r_min.to_bits(), s.sigma_theta.to_bits()]
        })
        .collect();
    (sim.map.probabilities().iter().map(|v| v.to_bits()).collect(), st)
}

fn run_bytes(w: &std::sync::Arc<World>, threads: usize, dims: usize, mode: Mode) -> (Vec<u32>, Vec<u32>) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        if dims == 3 { fingerprint::<3>(w, "os1-16", mode) } else { fingerprint::<2>(w, "planar-360", mode) }
    })
}

#[test]
fn same_seed_same_map_for_any_thread_count() {
    let w = world("tree-sparse-1");
    for dims in [2, 3] {
        let a = run_bytes(&w, 1, dims, Mode::Teleport);
        let b = run_bytes(&w, 2, dims, Mode::Teleport);
        let c = run_bytes(&w, 3, dims, Mode::Teleport);
        assert!(a == b && b == c, "{dims}D differs across thread counts");
        // From the test's thread a 3D scan is walked in parallel chunks, from a pool's worker
        // in one task: the same map.
        let d = if dims == 3 {
            fingerprint::<3>(&w, "os1-16", Mode::Teleport)
        } else {
            fingerprint::<2>(&w, "planar-360", Mode::Teleport)
        };
        assert!(a == d, "{dims}D: the walk outside a pool differs");
        assert!(a.0.iter().any(|&v| v != 0.5f32.to_bits()));
    }
}

#[test]
fn husky_mode_respects_limits_and_scans_every_tenth_of_a_second() {
    let w = world("rect-single");
    let mut sim = Sim::<2>::new(&w, cfg("planar-360", Mode::Husky, 0, 3)).unwrap();
    sim.run(&Route::Waypoints(vec![[-10.0, 0.0], [-10.0, 5.0]]), |_, _| {}).unwrap();
    let t = &sim.trajectory;
    assert!(t.len() > 50, "{} scans", t.len());
    for w2 in t.windows(2).skip(1) {
        let dt = w2[1].t - w2[0].t;
        assert!((dt - 0.1).abs() < 1e-3, "scan period {dt}");
        let d = (w2[1].truth.x - w2[0].truth.x).hypot(w2[1].truth.y - w2[0].truth.y);
        assert!(d <= 1.0 * dt + 1e-4, "speed {}", d / dt);
    }
    let last = t.last().unwrap().truth;
    assert!((last.x + 10.0).abs() < 0.2 && (last.y - 5.0).abs() < 0.2, "ended at {last:?}");
}

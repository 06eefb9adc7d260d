//! Range noise (Table 3.1) and lidar geometry.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sylva_env::robot::Pose;
use sylva_env::sensor::{Lidar, LidarConfig, RangeNoise, noise::Component};
use sylva_env::world::{Mesh, Scene};

#[test]
fn mixture_shares_and_components_with_a_fixed_seed() {
    let noise = RangeNoise::default();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let n = 400_000;
    let (r0, r_min) = (10.0f32, 0.3f32);
    let (mut g, mut s, mut u) = (Vec::new(), 0usize, 0usize);
    for _ in 0..n {
        let (r, c) = noise.sample(r0, r_min, &mut rng);
        match c {
            Component::Gaussian => g.push((r - r0) as f64),
            Component::Short => {
                s += 1;
                assert!(r <= r0, "a short return is never longer");
                assert!(r0 - r < 10.0 * 0.01 * r0);
            }
            Component::Random => {
                u += 1;
                assert!(r >= r_min && r <= r0 + 0.03);
            }
        }
    }
    // Shares within 5 binomial standard deviations of 96 / 3.9 / 0.1 %.
    let within = |count: usize, p: f64| {
        let sd = (n as f64 * p * (1.0 - p)).sqrt();
        (count as f64 - n as f64 * p).abs() < 5.0 * sd
    };
    assert!(within(g.len(), 0.96), "gaussian {}", g.len());
    assert!(within(s, 0.039), "short {s}");
    assert!(within(u, 0.001), "random {u}");
    let mean = g.iter().sum::<f64>() / g.len() as f64;
    let sd = (g.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
    assert!(mean.abs() < 1e-4, "mean {mean}");
    assert!((sd - 0.008).abs() < 1e-4, "sd {sd}");
}

#[test]
fn noise_off_is_exact() {
    let noise = RangeNoise { enabled: false, ..Default::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    assert_eq!(noise.apply(7.25, 0.3, &mut rng), 7.25);
}

fn os1_16() -> LidarConfig {
    sylva_env::config::load::<LidarConfig>("lidars", "os1-16").unwrap().0
}

#[test]
fn os1_16_geometry_and_ranges_on_a_flat_ground() {
    let mut cfg = os1_16();
    cfg.range_noise.enabled = false;
    let lidar = Lidar::new(cfg);
    assert_eq!(lidar.beams(), 16 * 512);
    // No assets: ground plane and walls at ±29.95 m only.
    let scene = Scene::new(&Mesh::default(), 29.95, 6.0);
    let pose = Pose::new(0.0, 0.0, 0.3);
    let r = lidar.ranges(&scene, &pose, 0);
    // The lowest channel (−22.5°) meets the ground at 0.42 / sin(22.5°) = 1.0975 m.
    let want = 0.42 / 22.5f32.to_radians().sin();
    for &v in &r[..512] {
        assert!((v - want).abs() < 1e-4, "{v} vs {want}");
    }
    // Horizontal-ish upward channels see the walls beyond 20 m: no return (+∞).
    assert!(r[15 * 512..].iter().all(|&v| v == f32::INFINITY));
    let scan = lidar.scan3(&scene, &pose, &pose, 0, 0.15);
    assert!(scan.points.iter().filter(|p| p.p[2] < 0.15).all(|p| p.ground));
    assert!(scan.points.iter().all(|p| (p.p[2] < 0.15) == p.ground));
}

#[test]
fn ranges_do_not_depend_on_the_thread_count() {
    let lidar = Lidar::new(os1_16());
    let scene = Scene::new(&Mesh::default(), 29.95, 6.0);
    let pose = Pose::new(3.0, -2.0, 1.0);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let a: Vec<u32> = one.install(|| lidar.ranges(&scene, &pose, 9)).iter().map(|v| v.to_bits()).collect();
    let b: Vec<u32> = two.install(|| lidar.ranges(&scene, &pose, 9)).iter().map(|v| v.to_bits()).collect();
    assert_eq!(a, b);
}

//! The simulated Total Station survey against the world's ground truth: rasterizing it marks
//! the ground-truth voxels the stations see, and nothing else.

use sylva_assess::reference::rasterize;
use sylva_env::config::load;
use sylva_env::sensor::LidarConfig;
use sylva_env::sensor::tls::{stations, survey};
use sylva_env::world::{World, WorldConfig};

#[test]
fn a_three_station_survey_marks_every_ground_truth_voxel_the_stations_see() {
    let (wc, _) = load::<WorldConfig>("worlds", "tree-sparse-1").unwrap();
    let world = World::build(&wc, None).unwrap();
    let (tls, _) = load::<LidarConfig>("lidars", "tls-ts60").unwrap();
    let st = stations(&world.scene, world.half(), 3, tls.height).unwrap();
    let points = survey(&world.scene, &tls, &st, 7);
    let spec = world.grid3(0.1, 6.0, 1.0);
    let gt = world.ground_truth(&spec);
    let raster = rasterize(&points, spec, 0.0);
    // Every rasterized voxel is a ground-truth voxel (asset returns only, no range noise).
    let marked: Vec<usize> = (0..spec.len()).filter(|&i| raster.gt.data[i] == 1.0).collect();
    assert!(marked.len() > 5_000, "{} voxels", marked.len());
    assert!(marked.iter().all(|&i| gt.data[i] == 1), "a reference point outside the ground truth");
    // A ground-truth voxel is seen when rays from a station towards a 3 × 3 × 3 lattice of
    // points inside it first meet an asset inside it: a visibility test independent of the scan
    // pattern. `best` is the most such rays from one station, `near` the nearest station's
    // distance among those that see it.
    let mut rows = Vec::new();
    for i in (0..spec.len()).filter(|&i| gt.data[i] == 1) {
        let c = spec.unlinear(i);
        let lo: [f32; 3] = std::array::from_fn(|a| spec.origin[a] + c[a] as f32 * spec.res);
        let (mut best, mut near) = (0, f32::INFINITY);
        for o in &st {
            let n = (0..27)
                .filter(|&s| {
                    let f = [s % 3, (s / 3) % 3, s / 9].map(|k| 0.1 + 0.4 * k as f32);
                    let q: [f32; 3] = std::array::from_fn(|a| lo[a] + f[a] * spec.res);
                    let v: [f32; 3] = std::array::from_fn(|a| q[a] - o[a]);
                    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                    let d = v.map(|x| x / len);
                    match world.scene.cast_surface(None, *o, d, tls.max_range) {
                        Some((t, true)) if t > tls.min_range => {
                            let h: [f32; 3] = std::array::from_fn(|a| o[a] + t * d[a]);
                            (0..3).all(|a| h[a] >= lo[a] - 1e-4 && h[a] <= lo[a] + spec.res + 1e-4)
                        }
                        _ => false,
                    }
                })
                .count();
            best = best.max(n);
            if n > 0 {
                near = near.min(((lo[0] - o[0]).powi(2) + (lo[1] - o[1]).powi(2)).sqrt());
            }
        }
        rows.push((best, near, raster.gt.data[i] == 1.0));
    }
    let share = |keep: &dyn Fn(&(usize, f32, bool)) -> bool| {
        let s: Vec<_> = rows.iter().filter(|r| keep(r)).collect();
        (s.iter().filter(|r| r.2).count() as f64 / s.len() as f64, s.len())
    };
    let (any, n_any) = share(&|r| r.0 >= 1);
    let (three, n_three) = share(&|r| r.0 >= 3);
    eprintln!("seen by ≥ 1 of 27 rays: {n_any} voxels, {:.2} % marked", 100.0 * any);
    eprintln!("seen by ≥ 3 of 27 rays: {n_three} voxels, {:.2} % marked", 100.0 * three);
    for (lo, hi) in [(0.0, 10.0), (10.0, 20.0), (20.0, 30.0), (30.0, 100.0)] {
        let (s, n) = share(&|r| r.0 >= 1 && r.1 >= lo && r.1 < hi);
        eprintln!("  nearest seeing station {lo}–{hi} m: {n} voxels, {:.2} % marked", 100.0 * s);
    }
    assert!(n_three > 5_000, "{n_three} voxels seen");
    // A visible surface of at least about a ninth of the voxel's cross-section is sampled by the
    // 0.05° pattern at the site's distances; thinner slivers and twigs farther than 20 m fall
    // between its rays (2.6 cm apart at 30 m), as they do for a real scanner.
    assert!(three >= 0.99, "{three:.4} of the voxels seen by ≥ 3 rays marked");
    assert!(any >= 0.94, "{any:.4} of the voxels seen by any ray marked");
}

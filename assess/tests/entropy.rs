//! MME / MPV (SPEC §12.2) on hand-computed clouds and against a brute-force reference: every
//! pair of points tested, the covariance summed directly, its eigenvalues by Jacobi rotations.

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sylva_assess::entropy::{EntropyConfig, binned_entropy, point_entropy};

/// A 3 × 3 × 3 lattice of spacing `s` around `c`.
fn lattice(c: [f32; 3], s: f32) -> Vec<[f32; 3]> {
    let mut v = Vec::new();
    for i in -1..=1 {
        for j in -1..=1 {
            for k in -1..=1 {
                v.push([c[0] + i as f32 * s, c[1] + j as f32 * s, c[2] + k as f32 * s]);
            }
        }
    }
    v
}

#[test]
fn a_small_lattice_has_the_covariance_of_its_axes() {
    // Spacing 0.05: the lattice's diameter is 0.1·√3 < 0.3, so each point's neighbours are all
    // 27, and Σ = v·I with v the variance of {−s, 0, s} over 27 points: 18 s² / 27.
    let s = 0.05f64;
    let pts = lattice([1.0, 2.0, 0.5], s as f32);
    let pe = point_entropy(&pts, &EntropyConfig::default());
    let v = 18.0 * s * s / 27.0;
    let h = 1.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * v).ln();
    for (a, b) in pe.entropy.iter().zip(&pe.plane_variance) {
        assert!((a - h).abs() < 1e-5, "{a} vs {h}");
        assert!((b - v).abs() < 1e-8, "{b} vs {v}");
    }
    assert!((pe.mme().unwrap() - h).abs() < 1e-5);
    assert!((pe.mpv().unwrap() - v).abs() < 1e-8);
}

#[test]
fn a_plane_has_no_entropy_and_no_plane_variance() {
    let pts: Vec<[f32; 3]> =
        (0..100).map(|i| [(i % 10) as f32 * 0.05, (i / 10) as f32 * 0.05, 1.0]).collect();
    let pe = point_entropy(&pts, &EntropyConfig::default());
    assert!(pe.entropy.iter().all(|h| h.is_nan()), "det Σ = 0 on a plane");
    assert!(pe.plane_variance.iter().all(|v| v.abs() < 1e-12));
    assert_eq!(pe.mme(), None);
}

#[test]
fn points_with_too_few_neighbours_are_skipped() {
    // 14 points in a tight cluster (fewer than 15), one far away, one not finite.
    let mut pts: Vec<[f32; 3]> = lattice([0.0; 3], 0.05).into_iter().take(14).collect();
    pts.push([10.0, 0.0, 0.0]);
    pts.push([f32::NAN, 0.0, 0.0]);
    let pe = point_entropy(&pts, &EntropyConfig::default());
    assert!(pe.entropy.iter().chain(&pe.plane_variance).all(|x| x.is_nan()));
    assert_eq!((pe.mme(), pe.mpv()), (None, None));
    let pe = point_entropy(&pts, &EntropyConfig { radius: 0.3, min_neighbours: 14 });
    assert!(pe.plane_variance[..14].iter().all(|v| !v.is_nan()));
    assert!(pe.plane_variance[14].is_nan() && pe.plane_variance[15].is_nan());
}

/// Eigenvalues of a symmetric 3 × 3 matrix by cyclic Jacobi rotations, ascending.
fn jacobi(mut a: [[f64; 3]; 3]) -> [f64; 3] {
    for _ in 0..50 {
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
            let mut b = a;
            for k in 0..3 {
                b[k][p] = c * a[k][p] - s * a[k][q];
                b[k][q] = s * a[k][p] + c * a[k][q];
            }
            let b2 = b;
            for k in 0..3 {
                b[p][k] = c * b2[p][k] - s * b2[q][k];
                b[q][k] = s * b2[p][k] + c * b2[q][k];
            }
            a = b;
        }
    }
    let mut e = [a[0][0], a[1][1], a[2][2]];
    e.sort_by(f64::total_cmp);
    e
}

/// A noisy ground plane, a noisy trunk and scattered points: flat, curved and sparse parts.
fn forest_patch(seed: u64) -> Vec<[f32; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts: Vec<[f32; 3]> = Vec::new();
    for _ in 0..1500 {
        pts.push([rng.random_range(0.0..2.0), rng.random_range(0.0..2.0), rng.random_range(-0.01..0.01)]);
    }
    for _ in 0..800 {
        let a: f32 = rng.random_range(0.0..std::f32::consts::TAU);
        let r = 0.2 + rng.random_range(-0.01..0.01);
        pts.push([1.0 + r * a.cos(), 1.0 + r * a.sin(), rng.random_range(0.0..1.5)]);
    }
    for _ in 0..200 {
        pts.push([rng.random_range(0.0..2.0), rng.random_range(0.0..2.0), rng.random_range(0.0..2.0)]);
    }
    pts
}

#[test]
fn equals_a_brute_force_reference_on_a_random_cloud() {
    let pts = forest_patch(7);
    let cfg = EntropyConfig::default();
    let pe = point_entropy(&pts, &cfg);
    let (mut defined, mut skipped) = (0, 0);
    for (i, p) in pts.iter().enumerate() {
        // Offsets and their length in f32, as the spec (and PCL's radius search) has them.
        let nb: Vec<[f64; 3]> = pts
            .iter()
            .map(|q| [0, 1, 2].map(|c| q[c] - p[c]))
            .filter(|d| d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= 0.09f64 as f32)
            .map(|d| d.map(f64::from))
            .collect();
        if nb.len() < 15 {
            assert!(pe.entropy[i].is_nan() && pe.plane_variance[i].is_nan());
            skipped += 1;
            continue;
        }
        let n = nb.len() as f64;
        let mu = [0, 1, 2].map(|c| nb.iter().map(|d| d[c]).sum::<f64>() / n);
        let mut cov = [[0.0; 3]; 3];
        for d in &nb {
            for a in 0..3 {
                for b in 0..3 {
                    cov[a][b] += (d[a] - mu[a]) * (d[b] - mu[b]) / n;
                }
            }
        }
        let e = jacobi(cov);
        let h = 0.5 * ((2.0 * std::f64::consts::PI * std::f64::consts::E).powi(3) * e[0] * e[1] * e[2]).ln();
        assert!(
            (pe.plane_variance[i] - e[0]).abs() <= 1e-9 * e[2],
            "point {i}: {} vs {}",
            pe.plane_variance[i],
            e[0]
        );
        assert!((pe.entropy[i] - h).abs() < 1e-6, "point {i}: {} vs {h}", pe.entropy[i]);
        defined += 1;
    }
    assert!(defined > 2000 && skipped > 20, "{defined} defined, {skipped} skipped");
    // The same values with one thread as with two.
    let one =
        rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| point_entropy(&pts, &cfg));
    let two =
        rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(|| point_entropy(&pts, &cfg));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.entropy), bits(&two.entropy));
    assert_eq!(bits(&one.plane_variance), bits(&pe.plane_variance));
}

#[test]
fn bins_hold_the_means_of_their_points_whatever_the_order_and_threads() {
    let mut pts = forest_patch(11);
    pts.push([f32::NAN, 0.5, 0.5]);
    let cfg = EntropyConfig::default();
    let pe = point_entropy(&pts, &cfg);
    // Four 1 m columns of the 2 m patch; points beyond it (none here but the NaN) in no bin.
    let bin = |p: &[f32; 3]| -> Option<usize> {
        (p[0].is_finite() && p[1].is_finite()).then(|| (p[0] as usize).min(1) * 2 + (p[1] as usize).min(1))
    };
    let run = |pts: &[[f32; 3]], threads: usize| {
        let mut v = pts.to_vec();
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| binned_entropy(&mut v, &cfg, 4, bin))
    };
    let b = run(&pts, 2);
    for k in 0..4 {
        let of = |v: &[f64]| -> Vec<f64> {
            pts.iter().zip(v).filter(|(p, x)| bin(p) == Some(k) && !x.is_nan()).map(|(_, x)| *x).collect()
        };
        let (h, v) = (of(&pe.entropy), of(&pe.plane_variance));
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        assert_eq!(b.bins[k].points, pts.iter().filter(|p| bin(p) == Some(k)).count());
        assert_eq!((b.bins[k].n_entropy, b.bins[k].n_plane_variance), (h.len(), v.len()));
        assert!((b.bins[k].mme().unwrap() - mean(&h)).abs() < 1e-12);
        assert!((b.bins[k].mpv().unwrap() - mean(&v)).abs() < 1e-15);
    }
    assert_eq!(b.total.points, pts.len());
    assert!((b.total.mme().unwrap() - pe.mme().unwrap()).abs() < 1e-12);
    // Bit for bit the same with one thread, and with the points shuffled.
    assert_eq!(run(&pts, 1), b);
    pts.shuffle(&mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(run(&pts, 2), b);
}

#[test]
fn ranges_are_checked() {
    assert!(EntropyConfig::default().validate("--mme").is_ok());
    let e = EntropyConfig { radius: 0.0, min_neighbours: 15 }.validate("--mme").unwrap_err();
    assert_eq!(e.to_string(), "--mme: `radius` = 0 is out of range (allowed 0.01 ..= 10)");
    assert!(EntropyConfig { radius: 0.3, min_neighbours: 3 }.validate("--mme").is_err());
}

//! The seven metrics on hand-computed cuboids, identities, worst values, dense vs separable
//! Sinkhorn, Q (SPEC §4–§5).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sylva_quality::*;

const RES: f64 = 0.1;

fn c2(shape: &[usize]) -> CuboidShape<'_> {
    CuboidShape { shape, res: RES }
}

/// A 4×4 cuboid with `value` everywhere and the listed voxels set.
fn grid4(base: f32, set: &[((usize, usize), f32)]) -> Vec<f32> {
    let mut v = vec![base; 16];
    for &((i, j), p) in set {
        v[i * 4 + j] = p;
    }
    v
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn one_voxel_off_by_one() {
    let cfg = QualityConfig::default();
    let gt = grid4(0.0, &[((1, 1), 1.0)]);
    let rec = grid4(0.4, &[((1, 2), 0.9)]);
    let c = c2(&[4, 4]);
    // d(rec, gt) = 0.1 m = d_r: covered and accurate.
    assert_eq!(cov(&rec, &gt, c, &cfg), 1.0);
    assert_eq!(acc(&rec, &gt, c, &cfg), 1.0);
    assert!(close(ahd(&rec, &gt, c, &cfg), 0.1, 1e-12));
    // TP 0, TN 14, FP 1, FN 1: f_c = (15·15 + 1·1)/16 = 14.125, KAP = −0.125/1.875.
    assert!(close(kap(&rec, &gt, &cfg), -0.06666666666666667, 1e-12));
    // Σ KL with m = 1e-12 (computed by hand in f64).
    assert!(close(dkl(&rec, &gt, &cfg), 185.7600052177502, 1e-6), "{}", dkl(&rec, &gt, &cfg));
    assert!(close(l1(&rec), 0.4 * 15.0 + 0.9, 1e-6));
}

#[test]
fn dkl_equals_the_voxel_sum() {
    // The memo (64 slots, collisions with 1000 distinct values) and the 0/1 fast path against
    // eq 4.10 written out, for binary and for soft ground truth.
    let cfg = QualityConfig::default();
    let m = cfg.margin;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let direct = |rec: &[f32], gt: &[f32]| -> f64 {
        rec.iter()
            .zip(gt)
            .map(|(&p, &g)| {
                let (p, g) = ((p as f64).clamp(m, 1.0 - m), (g as f64).clamp(m, 1.0 - m));
                (1.0 - p) * ((1.0 - p) / (1.0 - g)).ln() + p * (p / g).ln()
            })
            .sum()
    };
    for distinct in [3usize, 1000] {
        let rec: Vec<f32> =
            (0..1000).map(|_| (rng.random_range(0..distinct) as f32 + 0.5) / distinct as f32).collect();
        let binary: Vec<f32> = (0..1000).map(|_| if rng.random_bool(0.2) { 1.0 } else { 0.0 }).collect();
        let soft: Vec<f32> = (0..1000).map(|_| rng.random_range(0.0..1.0)).collect();
        for gt in [&binary, &soft] {
            let (a, b) = (dkl(&rec, gt, &cfg), direct(&rec, gt));
            assert!(close(a, b, 1e-9), "{distinct} values: {a} vs {b}");
        }
    }
}

#[test]
fn far_and_partial_matches() {
    let cfg = QualityConfig::default();
    let c = c2(&[4, 4]);
    // Opposite corners: √18 voxels apart.
    let gt = grid4(0.0, &[((0, 0), 1.0)]);
    let rec = grid4(0.3, &[((3, 3), 0.95)]);
    assert_eq!((cov(&rec, &gt, c, &cfg), acc(&rec, &gt, c, &cfg)), (0.0, 0.0));
    assert!(close(ahd(&rec, &gt, c, &cfg), 0.4242640687119285, 1e-9));
    // gt at (0,0), (0,3); rec at (0,1): d_PS = 0.1, d_SP = (0.1 + 0.2)/2 = 0.15.
    let gt = grid4(0.0, &[((0, 0), 1.0), ((0, 3), 1.0)]);
    let rec = grid4(0.3, &[((0, 1), 0.95)]);
    assert_eq!(cov(&rec, &gt, c, &cfg), 0.5);
    assert_eq!(acc(&rec, &gt, c, &cfg), 1.0);
    assert!(close(ahd(&rec, &gt, c, &cfg), 0.15, 1e-9));
    // A larger registration distance covers the second voxel too.
    let loose = QualityConfig { reg_dist: 0.2, ..QualityConfig::default() };
    assert_eq!(cov(&rec, &gt, c, &loose), 1.0);
    // The threshold decides U_rec: at p̂ = 0.96 nothing is reconstructed.
    let strict = QualityConfig { threshold: 0.96, ..QualityConfig::default() };
    assert_eq!(cov(&rec, &gt, c, &strict), 0.0);
    assert!(close(ahd(&rec, &gt, c, &strict), c.worst_ahd(), 1e-12));
}

fn random_surface(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    // A tilted plane through the cube, one voxel thick.
    let (a, b) = (rng.random_range(-0.8f32..0.8), rng.random_range(-0.8f32..0.8));
    let mut v = vec![0.0f32; n * n * n];
    for i in 0..n {
        for j in 0..n {
            let k =
                (n as f32 / 2.0 + a * (i as f32 - n as f32 / 2.0) + b * (j as f32 - n as f32 / 2.0)).round();
            if (0.0..n as f32).contains(&k) {
                v[(i * n + j) * n + k as usize] = 1.0;
            }
        }
    }
    v
}

#[test]
fn identical_cuboids() {
    let cfg = QualityConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let shape = [10, 10, 10];
    let c = CuboidShape { shape: &shape, res: RES };
    for _ in 0..5 {
        let gt = random_surface(&mut rng, 10);
        let rec = gt.clone();
        assert_eq!(cov(&rec, &gt, c, &cfg), 1.0);
        assert_eq!(acc(&rec, &gt, c, &cfg), 1.0);
        assert_eq!(ahd(&rec, &gt, c, &cfg), 0.0);
        assert_eq!(kap(&rec, &gt, &cfg), 1.0);
        assert!(dkl(&rec, &gt, &cfg).abs() < 1e-9);
        // Entropic OT with α = 1 (in voxel units²) blurs even an identity: the plan spreads
        // mass to neighbours at cost 1. So "≈ 0" means far below a one-voxel shift.
        let same = wd_occ(&rec, &gt, c, &cfg);
        let mut shifted = vec![0.0f32; 1000];
        for i in 0..1000 {
            if i % 10 != 9 {
                shifted[i + 1] = gt[i];
            }
        }
        let moved = wd_occ(&shifted, &gt, c, &cfg);
        assert!(same >= 0.0 && same < 0.6 * moved, "identical {same}, shifted {moved}");
    }
}

#[test]
fn evaluate_gives_each_metric_functions_value() {
    // `evaluate` computes COV and AHD from one shared distance transform: the values must be
    // those of `cov` and `ahd` on their own, for covered, partial and empty reconstructions.
    let cfg = QualityConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 10;
    let (cubs, side) = (3usize, 30usize);
    let shape = [side, side, n];
    let (mut gt, mut rec) = (vec![0.0f32; side * side * n], vec![0.5f32; side * side * n]);
    let at = |i: usize, j: usize, k: usize| (i * side + j) * n + k;
    for ci in 0..cubs {
        for cj in 0..cubs {
            let surf = random_surface(&mut rng, n);
            let kind = rng.random_range(0..4);
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        let g = surf[(i * n + j) * n + k];
                        // 0: the surface; 1: part of it; 2: noise; 3: nothing occupied.
                        let r = match kind {
                            0 => g * 0.9 + 0.05,
                            1 if rng.random_bool(0.5) => g * 0.9 + 0.05,
                            1 => 0.3,
                            2 if rng.random_bool(0.1) => 0.9,
                            _ => 0.2,
                        };
                        gt[at(ci * n + i, cj * n + j, k)] = g;
                        rec[at(ci * n + i, cj * n + j, k)] = r;
                    }
                }
            }
        }
    }
    let side3 = [n; 3];
    let c = CuboidShape { shape: &side3, res: RES };
    let all = evaluate(&rec, &gt, shape, RES, n, &cfg, |_| true);
    let mut occ = 0;
    for q in &all {
        let cut = |v: &[f32]| {
            let mut out = Vec::new();
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        out.push(v[at(q.index[0] * n + i, q.index[1] * n + j, q.index[2] * n + k)]);
                    }
                }
            }
            out
        };
        let (r, g) = (cut(&rec), cut(&gt));
        if q.set == Set::Occ && q.observed {
            occ += 1;
            assert_eq!(q.metrics.cov, Some(cov(&r, &g, c, &cfg)), "{:?}", q.index);
            assert_eq!(q.metrics.ahd, Some(ahd(&r, &g, c, &cfg)), "{:?}", q.index);
            assert_eq!(q.metrics.acc, Some(acc(&r, &g, c, &cfg)), "{:?}", q.index);
        }
    }
    assert_eq!(occ, cubs * cubs);
}

#[test]
fn separable_sinkhorn_equals_dense() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let cfg = SinkhornConfig::default();
    for shape in [vec![4usize, 5, 3], vec![6, 7], vec![5, 5, 5]] {
        let n: usize = shape.iter().product();
        let va: Vec<f32> =
            (0..n).map(|_| if rng.random_bool(0.3) { rng.random_range(0.5..1.0) } else { 0.2 }).collect();
        let vb: Vec<f32> = (0..n).map(|_| if rng.random_bool(0.2) { 1.0 } else { 0.0 }).collect();
        let a = wd::occ_histogram(&va, cfg.eps);
        let b = wd::occ_histogram(&vb, cfg.eps);
        let (s, its) = wd::sinkhorn_separable(&a, &b, &shape, &cfg);
        let (d, itd) = wd::sinkhorn_dense(&a, &b, &shape, &cfg);
        assert_eq!(its, itd, "same iterations");
        assert!(close(s, d, 1e-9), "{shape:?}: separable {s} dense {d}");
        assert!(s > 0.0);
    }
}

#[test]
fn batched_sinkhorn_equals_one_at_a_time() {
    // 11 pairs through 8 lanes: refills, lanes converging at different iterations, idle lanes
    // at the end; each value must be bit-identical to a lone solve.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cfg = SinkhornConfig::default();
    for shape in [vec![10usize, 10, 10], vec![10, 10], vec![4, 6, 5]] {
        let n: usize = shape.iter().product();
        let hists: Vec<(Vec<f64>, Vec<f64>)> = (0..11)
            .map(|k| {
                let p = 0.05 + 0.03 * k as f64;
                let va: Vec<f32> = (0..n)
                    .map(|_| if rng.random_bool(p) { rng.random_range(0.5..1.0) } else { 0.3 })
                    .collect();
                let vb: Vec<f32> = (0..n).map(|_| if rng.random_bool(0.15) { 1.0 } else { 0.0 }).collect();
                (wd::occ_histogram(&va, cfg.eps), wd::occ_histogram(&vb, cfg.eps))
            })
            .collect();
        let pairs: Vec<(&[f64], &[f64])> = hists.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
        let batch = wd::sinkhorn_many(&pairs, &shape, &cfg);
        let mut iters = std::collections::BTreeSet::new();
        for (k, (a, b)) in pairs.iter().enumerate() {
            assert_eq!(batch[k], wd::sinkhorn_separable(a, b, &shape, &cfg), "{shape:?} pair {k}");
            iters.insert(batch[k].1);
        }
        assert!(iters.len() > 1, "pairs should converge at different iterations: {iters:?}");
    }
}

#[test]
fn worst_values_of_unobserved_cuboids() {
    let cfg = QualityConfig::default();
    let shape = [10, 10, 10];
    let c = CuboidShape { shape: &shape, res: RES };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let gt = random_surface(&mut rng, 10);
    // Never observed: every voxel within 0.1 of 0.5.
    let rec = vec![0.55f32; 1000];
    let (set, observed, m) = cuboid_metrics(&rec, &gt, c, &cfg);
    assert_eq!((set, observed), (Set::Occ, false));
    assert_eq!((m.cov, m.acc, m.kap), (Some(0.0), Some(0.0), Some(-1.0)));
    assert!(close(m.ahd.unwrap(), 3f64.sqrt(), 1e-12), "√3 · RES with RES = 1 m");
    assert!(close(m.dkl.unwrap(), 27.631021115872286 * 1000.0, 1e-9));
    assert!(close(m.wd_occ.unwrap(), wd_occ(&vec![0.5; 1000], &gt, c, &cfg), 1e-12));
    assert_eq!(m.l1, None);
    // An unobserved empty cuboid: L1 = N, the rest n/a.
    let (set, observed, m) = cuboid_metrics(&rec, &[0.0; 1000], c, &cfg);
    assert_eq!((set, observed, m.l1, m.cov), (Set::Empty, false, Some(1000.0), None));
    // Observed empty: L1 = Σ p.
    let mut seen = vec![0.5f32; 1000];
    seen[7] = 0.4;
    let (_, observed, m) = cuboid_metrics(&seen, &[0.0; 1000], c, &cfg);
    assert!(observed && close(m.l1.unwrap(), 499.9, 1e-6));
}

#[test]
fn ahd_grows_under_false_occupied_voxels() {
    // N_occ degradation (SPEC §6): voxels set to p = 1 in a random order.
    let cfg = QualityConfig::default();
    let shape = [10, 10, 10];
    let c = CuboidShape { shape: &shape, res: RES };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..5 {
        let gt = random_surface(&mut rng, 10);
        let mut rec = gt.clone();
        let mut order: Vec<usize> = (0..1000).collect();
        for i in (1..1000).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let mut at = Vec::new();
        for (k, &i) in order.iter().enumerate() {
            rec[i] = 1.0;
            if [0, 50, 200, 500].contains(&k) {
                at.push(ahd(&rec, &gt, c, &cfg));
            }
        }
        assert!(at.windows(2).all(|w| w[1] > w[0]), "{at:?}");
    }
}

#[test]
fn evaluate_and_q_on_a_2d_map() {
    // 20×20 pixels at 0.1 m, 10-pixel cuboids: 4 cuboids. GT: one pixel in cuboid (0, 0).
    let at = |i: usize, j: usize| i * 20 + j;
    let mut gt = vec![0.0f32; 400];
    gt[at(3, 3)] = 1.0;
    let mut rec = vec![0.5f32; 400];
    rec[at(3, 3)] = 0.9; // cuboid (0,0): observed, COV 1
    rec[at(15, 2)] = 0.3; // cuboid (1,0): observed empty, L1 = 99·0.5 + 0.3
    let cfg = QualityConfig::default();
    let cubs = evaluate(&rec, &gt, [20, 20], 0.1, 10, &cfg, |_| true);
    assert_eq!(cubs.len(), 4);
    let find = |i: usize, j: usize| cubs.iter().find(|c| c.index == vec![i, j]).unwrap();
    assert_eq!((find(0, 0).set, find(0, 0).observed, find(0, 0).metrics.cov), (Set::Occ, true, Some(1.0)));
    assert!(close(find(1, 0).metrics.l1.unwrap(), 49.8, 1e-6));
    assert!(!find(0, 1).observed && !find(1, 1).observed);
    let s = summarize(&cubs, 100, CuboidShape { shape: &[10, 10], res: 0.1 }.worst_ahd());
    // Q over the two observed: (1 + (1 − 49.8/100)) / 2; Q_all adds two unobserved empties (0).
    assert!(close(s.q, (1.0 + 0.502) / 2.0, 1e-9));
    assert!(close(s.q_all, (1.0 + 0.502) / 4.0, 1e-9));
    // qroi: the observed terms over all four cuboids (SPEC §10), = Q × observed / cuboids.
    assert!(close(s.qroi, (1.0 + 0.502) / 4.0, 1e-9));
    assert!(close(s.q_ahd, (1.0 + 0.502) / 2.0, 1e-9), "AHD 0 gives 1");
    assert_eq!((s.cuboids, s.observed), (4, 2));
    // Q's parts: one observed U_occ cuboid (COV 1), one observed U_empty (1 − 0.498).
    assert_eq!((s.n_occ, s.n_empty), (1, 1));
    assert!(close(s.q_occ, 1.0, 1e-12) && close(s.q_empty, 0.502, 1e-9));
    // A region of interest keeps only some cuboids.
    assert_eq!(evaluate(&rec, &gt, [20, 20], 0.1, 10, &cfg, |c| c[0] == 0).len(), 2);
}

#[test]
fn edt_matches_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for shape in [vec![7usize, 5, 6], vec![9, 4], vec![10, 10, 10]] {
        let n: usize = shape.iter().product();
        let mask: Vec<bool> = (0..n).map(|_| rng.random_bool(0.05)).collect();
        let mut d = Vec::new();
        edt::squared_edt(&mask, &shape, &mut d);
        let coord = |mut i: usize| {
            let mut c = vec![0i64; shape.len()];
            for a in (0..shape.len()).rev() {
                c[a] = (i % shape[a]) as i64;
                i /= shape[a];
            }
            c
        };
        for (i, &got) in d.iter().enumerate() {
            let ci = coord(i);
            let want = (0..n)
                .filter(|&j| mask[j])
                .map(|j| coord(j).iter().zip(&ci).map(|(a, b)| ((a - b) * (a - b)) as f64).sum::<f64>())
                .fold(f64::INFINITY, f64::min);
            assert_eq!(got, want, "voxel {ci:?}");
        }
    }
}

#[test]
fn q_minmax_normalizes_by_the_observed_extremes() {
    let cub = |set: Set, observed: bool, cov: Option<f64>, l1: Option<f64>| CuboidQuality {
        index: vec![0, 0],
        set,
        observed,
        metrics: Metrics { cov, l1, ..Default::default() },
    };
    let cubs = vec![
        cub(Set::Occ, true, Some(0.2), None),
        cub(Set::Occ, true, Some(0.5), None),
        cub(Set::Occ, true, Some(1.0), None),
        cub(Set::Occ, false, Some(0.0), None),
        cub(Set::Empty, true, None, Some(10.0)),
        cub(Set::Empty, true, None, Some(30.0)),
    ];
    // COV → 0, 0.375, 1; L1 → 1 − 0, 1 − 1; the unobserved cuboid does not count.
    assert!((q_minmax(&cubs) - (0.0 + 0.375 + 1.0 + 1.0 + 0.0) / 5.0).abs() < 1e-12);
}

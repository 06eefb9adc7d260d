//! Viewpoint statistics on hand-made viewpoint sets (eq 5.1–5.5).

use sylva_env::grid::{GridSpec, ScanPoint};
use sylva_env::stats::{ViewpointStats, sector, sector_by_atan2f};

/// A single 1 m cell at [0, 1)³ (centre C = (0.5, 0.5, 0.5)); each viewpoint is one scan with
/// one ray ending at C.
fn cell_with(viewpoints: &[[f32; 3]]) -> sylva_env::stats::CellStats {
    let mut st = ViewpointStats::<3>::new(GridSpec::new([0.0; 3], 1.0, [1, 1, 1]), 64);
    for o in viewpoints {
        st.integrate(*o, &[ScanPoint { p: [0.5, 0.5, 0.5], ground: false }]);
    }
    st.get(0)
}

#[test]
fn two_opposite_viewpoints() {
    let s = cell_with(&[[5.5, 0.5, 0.5], [-4.5, 0.5, 0.5]]);
    assert_eq!(s.n_obs, 2);
    assert!((s.r_min - 5.0).abs() < 1e-5);
    assert_eq!(s.n_omega, 2);
    // U sums to 0: σ_θ = 1 − 0/2 = 1.
    assert!((s.sigma_theta - 1.0).abs() < 1e-6);
}

#[test]
fn repeated_viewpoint_has_no_spread() {
    let s = cell_with(&[[0.5, 3.5, 0.5], [0.5, 3.5, 0.5], [0.5, 3.5, 0.5]]);
    assert_eq!((s.n_obs, s.n_omega), (3, 1));
    assert!(s.sigma_theta.abs() < 1e-6);
    assert!((s.r_min - 3.0).abs() < 1e-6);
}

#[test]
fn perpendicular_viewpoints_and_r_min() {
    // U1 = +x, U2 = +y: R = √2, σ_θ = 1 − √2/2.
    let s = cell_with(&[[10.5, 0.5, 0.5], [0.5, 2.5, 0.5]]);
    assert!((s.sigma_theta - (1.0 - 2f32.sqrt() / 2.0)).abs() < 1e-5);
    assert!((s.r_min - 2.0).abs() < 1e-6);
    assert_eq!(s.n_omega, 2);
}

#[test]
fn single_view_sigma_is_zero_and_unseen_is_infinite() {
    let s = cell_with(&[[3.5, 0.5, 0.5]]);
    assert_eq!(s.sigma_theta, 0.0);
    let st = ViewpointStats::<3>::new(GridSpec::new([0.0; 3], 1.0, [1, 1, 1]), 64);
    let u = st.get(0);
    assert_eq!((u.n_obs, u.n_omega), (0, 0));
    assert!(u.r_min.is_infinite());
}

#[test]
fn sectors_follow_eq_5_3() {
    // θ = atan2(dy, dx); sector = ⌊(θ + π)·32 / 2π⌋ mod 32.
    assert_eq!(sector(1.0, 0.0), 16); // θ = 0
    assert_eq!(sector(0.0, 1.0), 24); // θ = π/2
    assert_eq!(sector(-1.0, -1e-6), 0); // θ → −π
    assert_eq!(sector(-1.0, 0.0), 0); // θ = π wraps to 0
    assert_eq!(sector(0.0, -1.0), 8); // θ = −π/2
    // Eight viewpoints around the cell: eight different sectors.
    let ring: Vec<[f32; 3]> = (0..8)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 8.0 + 0.05;
            [0.5 + 4.0 * a.cos(), 0.5 + 4.0 * a.sin(), 0.5]
        })
        .collect();
    let s = cell_with(&ring);
    assert_eq!((s.n_obs, s.n_omega), (8, 8));
    // Symmetric ring: the unit vectors cancel.
    assert!((s.sigma_theta - 1.0).abs() < 1e-5);
}

#[test]
fn a_cell_counts_once_per_scan_and_rays_through_it_count() {
    let mut st = ViewpointStats::<2>::new(GridSpec::new([0.0, 0.0], 1.0, [4, 1]), 64);
    // One scan from x = -2: two rays, one ending in cell 1, one passing through to cell 3.
    let o = [-2.0, 0.5];
    st.integrate(o, &[ScanPoint { p: [1.5, 0.5], ground: false }, ScanPoint { p: [3.5, 0.2], ground: true }]);
    let n: Vec<u32> = (0..4).map(|i| st.get(i).n_obs).collect();
    assert_eq!(n, vec![1, 1, 1, 1]);
    // r_min is measured to the cell centre.
    assert!((st.get(2).r_min - 4.5).abs() < 1e-6);
}

/// The sequential walk (scratch marks, then one observation per cell in index order, in runs of
/// a row's cells) and the parallel one (first ray per cell observes) give the same statistics,
/// bit for bit; also on rows longer than a run.
#[test]
fn sequential_and_parallel_walks_agree() {
    use rand::{RngExt, SeedableRng};
    for (spec, seed) in
        [(GridSpec::new([-3.0, 1.0], 1.0, [13, 11]), 9), (GridSpec::new([-3.0, 1.0], 0.25, [9, 170]), 10)]
    {
        let (mut seq, mut par) = (ViewpointStats::<2>::new(spec, 1 << 20), ViewpointStats::<2>::new(spec, 5));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (lo, hi) = (spec.origin, spec.max_corner());
        let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
        let mut longest = 0;
        for scan in 0..30 {
            let o = [rng.random_range(lo[0]..hi[0]), rng.random_range(lo[1]..hi[1])];
            let pts: Vec<ScanPoint<2>> = (0..200)
                .map(|_| ScanPoint {
                    p: [
                        rng.random_range(lo[0] - 0.4 * w..hi[0] + 0.4 * w),
                        rng.random_range(lo[1] - 0.4 * h..hi[1] + 0.4 * h),
                    ],
                    ground: false,
                })
                .collect();
            let before: Vec<u32> = (0..spec.len()).map(|i| seq.n_obs(i)).collect();
            seq.integrate(o, &pts);
            // From the test's thread: the parallel walk on the global pool.
            par.integrate(o, &pts);
            for i in 0..spec.len() {
                assert_eq!(seq.get(i), par.get(i), "scan {scan} cell {i}");
                assert_eq!(seq.sum_u(i), par.sum_u(i), "scan {scan} cell {i}");
                assert_eq!(seq.last_update(i), par.last_update(i), "scan {scan} cell {i}");
            }
            // The most cells of one row this scan observed.
            for row in 0..spec.shape[0] {
                let n = (0..spec.shape[1])
                    .filter(|&j| seq.n_obs(row * spec.shape[1] + j) > before[row * spec.shape[1] + j])
                    .count();
                longest = longest.max(n);
            }
        }
        assert!(seq.total_observations() > 1000);
        if spec.shape[1] > 64 {
            assert!(longest > 64, "a row observed more cells than a run holds: {longest}");
        }
    }
}

#[test]
fn the_fast_sector_equals_the_atan2f_formula() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let check = |dx: f32, dy: f32| assert_eq!(sector(dx, dy), sector_by_atan2f(dx, dy), "({dx}, {dy})");
    for _ in 0..400_000 {
        let (dx, dy) = (rng.random_range(-30.0f32..30.0), rng.random_range(-30.0f32..30.0));
        check(dx, dy);
        // Cell-centre offsets on the 1 m and 0.1 m lattices: exact diagonals and axes.
        check((dx.round() + 0.5).round(), dy.round());
        check((dx * 10.0).round() / 10.0, (dy * 10.0).round() / 10.0);
    }
    // At and around every sector boundary, at several ranges.
    for k in 0..32 {
        let phi = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / 32.0;
        for r in [0.05f64, 1.0, 7.3, 25.0] {
            for eps in [0.0, 1e-7, -1e-7, 1e-6, -1e-6, 3e-5, -3e-5, 1e-4, -1e-4] {
                let a = phi + eps;
                check((r * a.cos()) as f32, (r * a.sin()) as f32);
            }
        }
    }
    for (dx, dy) in
        [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (-1.0, -0.0), (-1.0, 0.0), (1e-30, -1e-30)]
    {
        check(dx, dy);
    }
}

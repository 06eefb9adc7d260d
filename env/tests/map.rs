//! Log-odds updates, clamping, at-most-once per scan with hit over miss, ground returns.

use sylva_env::grid::{Cell, GridSpec, MapConfig, OccupancyMap, ScanPoint, TernaryGrid};

fn line_map() -> OccupancyMap<2> {
    OccupancyMap::new(GridSpec::new([0.0, 0.0], 1.0, [6, 1]), &MapConfig::default())
}

fn hit(p: [f32; 2]) -> ScanPoint<2> {
    ScanPoint { p, ground: false }
}

#[test]
fn one_hit_one_miss_and_unknown() {
    let mut m = line_map();
    m.integrate([0.5, 0.5], &[hit([3.5, 0.5])]);
    let p: Vec<f32> = (0..6).map(|i| m.prob(i)).collect();
    for (i, v) in p[..3].iter().enumerate() {
        assert!((v - 0.4).abs() < 1e-4, "miss {i}: {v}");
    }
    assert!((p[3] - 0.7).abs() < 1e-4);
    assert_eq!(&p[4..], &[0.5, 0.5]);
    assert!(!m.is_known(4) && m.is_known(3));
}

#[test]
fn clamping_at_012_and_097() {
    let mut m = line_map();
    for _ in 0..40 {
        m.integrate([0.5, 0.5], &[hit([3.5, 0.5])]);
    }
    assert!((m.prob(3) - 0.97).abs() < 1e-4, "{}", m.prob(3));
    assert!((m.prob(1) - 0.12).abs() < 1e-4, "{}", m.prob(1));
    // From clamped-occupied, one miss: logit(0.97) + logit(0.4).
    m.integrate([0.5, 0.5], &[hit([5.5, 0.5])]);
    let l = (0.97f32 / 0.03).ln() + (0.4f32 / 0.6).ln();
    assert!((m.logodds(3) - l).abs() < 1e-4);
}

#[test]
fn at_most_once_per_scan_hit_wins() {
    let mut m = line_map();
    // Three rays in one scan: two pass cell 2 (a miss, once), one ends there (a hit wins).
    m.integrate([0.5, 0.5], &[hit([4.5, 0.5]), hit([4.6, 0.5]), hit([2.5, 0.5])]);
    assert!((m.prob(1) - 0.4).abs() < 1e-4);
    assert!((m.prob(2) - 0.7).abs() < 1e-4);
    assert!((m.prob(4) - 0.7).abs() < 1e-4, "two hits in one voxel count once");
    assert!((m.prob(3) - 0.4).abs() < 1e-4);
}

#[test]
fn ground_returns_are_misses_end_included() {
    let mut m = line_map();
    m.integrate([0.5, 0.5], &[ScanPoint { p: [3.5, 0.5], ground: true }]);
    for i in 0..=3 {
        assert!((m.prob(i) - 0.4).abs() < 1e-4);
    }
    // A ground return and a hit on the same voxel in one scan: the hit wins.
    let mut m = line_map();
    m.integrate([0.5, 0.5], &[ScanPoint { p: [3.5, 0.5], ground: true }, hit([3.4, 0.5])]);
    assert!((m.prob(3) - 0.7).abs() < 1e-4);
}

#[test]
fn the_stamp_wraps_without_losing_known_voxels() {
    let mut m = line_map();
    m.integrate([0.5, 0.5], &[hit([1.5, 0.5])]);
    for _ in 0..70_000 {
        m.integrate([5.5, 0.5], &[hit([4.5, 0.5])]);
    }
    assert!(m.is_known(0) && m.is_known(1));
    assert!((m.prob(1) - 0.7).abs() < 1e-4);
    assert!((m.prob(4) - 0.97).abs() < 1e-4);
}

#[test]
fn projection_frontiers_and_inflation() {
    // 3D column map 5×5×10 at 0.1 m: one occupied voxel at 0.45 m in the centre column.
    let cfg = MapConfig::default();
    let mut m = OccupancyMap::<3>::new(GridSpec::new([0.0; 3], 0.1, [5, 5, 10]), &cfg);
    m.integrate([0.05, 0.25, 0.45], &[hit3([0.25, 0.25, 0.45])]);
    let proj = TernaryGrid::from_map3(&m, &cfg);
    assert_eq!(*proj.get([2, 2]), Cell::Occupied);
    assert_eq!(*proj.get([0, 2]), Cell::Free);
    assert_eq!(*proj.get([3, 2]), Cell::Unknown);
    let f = proj.frontiers();
    assert_eq!(f, vec![[0, 2], [1, 2]]);
    let inflated = proj.inflate(0.1);
    let blocked: Vec<[usize; 2]> =
        (0..25).filter(|&i| inflated.data[i]).map(|i| inflated.spec.unlinear(i)).collect();
    assert_eq!(blocked, vec![[1, 2], [2, 1], [2, 2], [2, 3], [3, 2]]);
    assert!((proj.discovered_ratio(([0.0, 0.0], [0.5, 0.5])) - 3.0 / 25.0).abs() < 1e-9);
}

fn hit3(p: [f32; 3]) -> ScanPoint<3> {
    ScanPoint { p, ground: false }
}

/// A 23 × 19 × 17-voxel map at 0.1 m (no side a multiple of the 4-voxel bricks) after `scans`
/// scans of 30 hits each from random origins, all drawn from `rng`.
fn scanned_map(rng: &mut rand_chacha::ChaCha8Rng, scans: usize) -> OccupancyMap<3> {
    use rand::RngExt;
    let spec = GridSpec::new([0.0; 3], 0.1, [23, 19, 17]);
    let mut m = OccupancyMap::<3>::new(spec, &MapConfig::default());
    for _ in 0..scans {
        let o = [rng.random_range(0.0..2.3), rng.random_range(0.0..1.9), rng.random_range(0.0..1.7)];
        let pts: Vec<ScanPoint<3>> = (0..30)
            .map(|_| {
                hit3([rng.random_range(0.0..2.3), rng.random_range(0.0..1.9), rng.random_range(0.0..1.7)])
            })
            .collect();
        m.integrate(o, &pts);
    }
    m
}

#[test]
fn any_exceeds_in_matches_a_cell_by_cell_scan() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let m = scanned_map(&mut rng, 40);
    let spec = m.spec;
    let t = OccupancyMap::<3>::quantize(0.6);
    let mut seen = [0usize; 2];
    for _ in 0..300 {
        let lo: [usize; 3] = std::array::from_fn(|a| rng.random_range(0..spec.shape[a]));
        let hi: [usize; 3] = std::array::from_fn(|a| lo[a] + rng.random_range(1..12));
        let mut want = false;
        for i in lo[0]..hi[0].min(23) {
            for j in lo[1]..hi[1].min(19) {
                for k in lo[2]..hi[2].min(17) {
                    want |= m.exceeds_at([i, j, k], t);
                }
            }
        }
        assert_eq!(m.any_exceeds_in(lo, hi, t), want, "{lo:?}..{hi:?}");
        seen[want as usize] += 1;
    }
    assert!(seen[0] > 20 && seen[1] > 20, "{seen:?}");
}

#[test]
fn rows_of_probabilities_equal_prob_at() {
    use rand::{RngExt, SeedableRng};
    // The map's sides are no multiple of the bricks: rows start and end inside bricks.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let m = scanned_map(&mut rng, 60);
    let mut values = std::collections::BTreeSet::new();
    for _ in 0..500 {
        let first = [rng.random_range(0..23), rng.random_range(0..19), rng.random_range(0..17)];
        let n = rng.random_range(1..=17 - first[2]);
        let mut row = Vec::new();
        m.probs_row(first, n, &mut row);
        let want: Vec<f32> = (0..n).map(|k| m.prob_at([first[0], first[1], first[2] + k])).collect();
        assert_eq!(row, want, "{first:?} + {n}");
        values.extend(row.iter().map(|p| p.to_bits()));
    }
    // Unknown, free, clamped and occupied voxels were all read.
    assert!(values.len() > 5, "{} distinct values", values.len());
}

#[test]
fn tracked_counts_above_a_threshold_stay_exact() {
    use rand::{RngExt, SeedableRng};
    let cfg = MapConfig::default();
    let spec = GridSpec::new([0.0; 3], 0.1, [24, 20, 10]);
    let mut m = OccupancyMap::<3>::new(spec, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    m.track_above(4, 0.6);
    let t = OccupancyMap::<3>::quantize(0.6);
    for scan in 0..60 {
        let o = [rng.random_range(0.0..2.4), rng.random_range(0.0..2.0), rng.random_range(0.0..1.0)];
        // Many rays through few voxels: hits rise above 0.6, later misses bring them down.
        let pts: Vec<ScanPoint<3>> = (0..600)
            .map(|_| ScanPoint {
                p: [rng.random_range(0.0..2.4), rng.random_range(0.0..2.0), rng.random_range(0.0..1.0)],
                ground: rng.random_bool(0.3),
            })
            .collect();
        // From the test's thread: the parallel walk on the global pool.
        m.integrate(o, &pts);
        for i in 0..6 {
            for j in 0..5 {
                for k in 0..3 {
                    let mut n = 0;
                    for a in i * 4..i * 4 + 4 {
                        for b in j * 4..j * 4 + 4 {
                            for c in k * 4..(k * 4 + 4).min(10) {
                                n += m.exceeds_at([a, b, c], t) as u32;
                            }
                        }
                    }
                    assert_eq!(m.above_in([i, j, k], 4, 0.6), Some(n), "scan {scan} cuboid {i},{j},{k}");
                }
            }
        }
    }
    assert_eq!(m.above_in([0, 0, 0], 4, 0.8), None, "another threshold is not tracked");
}

/// Two maps tracking cuboids of `side` voxels above `p` hold the same voxels, counts and change
/// stamps.
fn assert_same_maps<const D: usize>(
    seq: &OccupancyMap<D>,
    par: &OccupancyMap<D>,
    side: usize,
    p: f32,
    scan: usize,
) {
    let spec = seq.spec;
    for i in 0..spec.len() {
        let c = spec.unlinear(i);
        assert_eq!(seq.is_known_at(c), par.is_known_at(c), "scan {scan} cell {c:?}");
        assert_eq!(seq.logodds_at(c), par.logodds_at(c), "scan {scan} cell {c:?}");
    }
    let cuboids = GridSpec::new(spec.origin, spec.res * side as f32, spec.shape.map(|n| n.div_ceil(side)));
    for i in 0..cuboids.len() {
        let q = cuboids.unlinear(i);
        assert_eq!(seq.above_in(q, side, p), par.above_in(q, side, p), "scan {scan} cuboid {q:?}");
        assert_eq!(seq.changed_in(q), par.changed_in(q), "scan {scan} cuboid {q:?}");
    }
}

/// The ground projection's state of every voxel: unknown (or known at log-odds 0), free,
/// occupied.
fn states<const D: usize>(m: &OccupancyMap<D>) -> Vec<i8> {
    (0..m.spec.len())
        .map(|i| match m.is_known(i) {
            false => 0,
            true => (m.logodds(i) > 0.0) as i8 - (m.logodds(i) < 0.0) as i8,
        })
        .collect()
}

/// Random scans (hits, ground returns, rays leaving the grid) into two maps, one walking every
/// scan sequentially through the scratch marks, the other in parallel chunks: the same map,
/// counts and change stamps after every scan. The sequential walk's change log lists exactly
/// the (x, y) columns where a voxel's projection state changed; the parallel one says its log
/// is incomplete.
fn sequential_and_parallel_walks_agree<const D: usize>(spec: GridSpec<D>, seed: u64) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let seq_cfg = MapConfig { rays_per_task: 1 << 20, ..MapConfig::default() };
    let par_cfg = MapConfig { rays_per_task: 7, ..MapConfig::default() };
    let (mut seq, mut par) = (OccupancyMap::<D>::new(spec, &seq_cfg), OccupancyMap::<D>::new(spec, &par_cfg));
    seq.track_above(4, 0.6);
    par.track_above(4, 0.6);
    seq.log_changes();
    par.log_changes();
    let mut cols = Vec::new();
    let hi = spec.max_corner();
    for scan in 0..40 {
        let o: [f32; D] = std::array::from_fn(|a| rng.random_range(spec.origin[a]..hi[a]));
        // Endpoints up to 30 % beyond the grid on each side; a small spot gets many hits.
        let pts: Vec<ScanPoint<D>> = (0..300)
            .map(|k| {
                let p = std::array::from_fn(|a| {
                    let w = hi[a] - spec.origin[a];
                    if k % 3 == 0 {
                        spec.origin[a] + 0.3 * w
                    } else {
                        rng.random_range(-0.3 * w..1.3 * w) + spec.origin[a]
                    }
                });
                ScanPoint { p, ground: rng.random_bool(0.3) }
            })
            .collect();
        let before = states(&seq);
        seq.integrate(o, &pts);
        // From the test's thread: the parallel walk on the global pool (from a rayon worker
        // the scan would be walked in one task).
        par.integrate(o, &pts);
        assert_same_maps(&seq, &par, 4, 0.6, scan);
        let after = states(&seq);
        let mut want: Vec<[usize; 2]> = (0..spec.len())
            .filter(|&i| after[i] != before[i])
            .map(|i| spec.unlinear(i))
            .map(|c| [c[0], c[1]])
            .collect();
        want.sort_unstable();
        want.dedup();
        assert!(seq.take_changes(&mut cols), "scan {scan}: the sequential walk lists every change");
        let mut got: Vec<[usize; 2]> =
            cols.iter().map(|&v| [(v >> 16) as usize, (v & 0xffff) as usize]).collect();
        got.sort_unstable();
        got.dedup();
        assert_eq!(got, want, "scan {scan}: the columns listed");
        assert!(!par.take_changes(&mut cols), "scan {scan}: a parallel walk lists nothing");
    }
    let mut fresh = OccupancyMap::<D>::new(spec, &seq_cfg);
    assert!(!fresh.take_changes(&mut cols), "no log without `log_changes`");
    fresh.track_above(4, 0.6);
    fresh.integrate(spec.origin, &[]);
    fresh.log_changes();
    assert!(!fresh.take_changes(&mut cols), "a log started after a scan missed its changes");
    assert!(fresh.take_changes(&mut cols) && cols.is_empty(), "and is complete from there");
    assert!(seq.known_count() > spec.len() / 4, "the scans reached the grid");
    // On a rayon worker (a VecEnv's env) the parallel config walks each scan in one task: its
    // log is complete, and the map is the sequential one.
    let mut worker = OccupancyMap::<D>::new(spec, &par_cfg);
    worker.track_above(4, 0.6);
    worker.log_changes();
    let mut again = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut seq2 = OccupancyMap::<D>::new(spec, &seq_cfg);
    seq2.track_above(4, 0.6);
    for scan in 0..10 {
        let o: [f32; D] = std::array::from_fn(|a| again.random_range(spec.origin[a]..hi[a]));
        let pts: Vec<ScanPoint<D>> = (0..300)
            .map(|_| ScanPoint {
                p: std::array::from_fn(|a| again.random_range(spec.origin[a]..hi[a])),
                ground: again.random_bool(0.3),
            })
            .collect();
        pool.install(|| worker.integrate(o, &pts));
        seq2.integrate(o, &pts);
        assert!(worker.take_changes(&mut cols), "scan {scan}: walked in one task on a worker");
        assert_same_maps(&seq2, &worker, 4, 0.6, scan);
    }
}

#[test]
fn sequential_and_parallel_walks_agree_2d() {
    sequential_and_parallel_walks_agree(GridSpec::new([-1.0, 2.0], 0.1, [70, 53]), 5);
}

#[test]
fn sequential_and_parallel_walks_agree_3d() {
    sequential_and_parallel_walks_agree(GridSpec::new([0.0, -1.0, 0.0], 0.1, [19, 23, 9]), 6);
}

/// Lidar-like 2D scans (360 rays from near the centre, most of them clearing to the max range,
/// some ending on two obstacles): the sequential walk starts each ray where it first nears a
/// brick that is not settled and leaves out the rays crossing settled free space only, the
/// parallel one walks every ray from its origin; the maps, tracked counts and change stamps
/// stay the same, and rays were left out.
#[test]
fn rays_started_late_or_left_out_change_nothing() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let spec = GridSpec::new([-12.0, -10.0], 0.1, [240, 200]);
    let seq_cfg = MapConfig { rays_per_task: 1 << 20, ..MapConfig::default() };
    let par_cfg = MapConfig { rays_per_task: 16, ..MapConfig::default() };
    let (mut seq, mut par) = (OccupancyMap::<2>::new(spec, &seq_cfg), OccupancyMap::<2>::new(spec, &par_cfg));
    seq.track_above(10, 0.8);
    par.track_above(10, 0.8);
    // Two discs the rays stop at.
    let discs = [([3.0f32, 1.0f32], 0.6f32), ([-4.0, -3.0], 1.0)];
    for scan in 0..40 {
        // Origins on a lattice of cell corners and centres too (exact ties in the walk).
        let o = if scan % 3 == 0 {
            [rng.random_range(-10..10) as f32 * 0.05, rng.random_range(-10..10) as f32 * 0.05]
        } else {
            [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)]
        };
        let pts: Vec<ScanPoint<2>> = (0..360)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 360.0 + 0.01 * scan as f32;
                let d = [a.cos(), a.sin()];
                let mut r = 6.0f32;
                for (c, rad) in discs {
                    // Ray–disc intersection (nearest root).
                    let (fx, fy) = (o[0] - c[0], o[1] - c[1]);
                    let b = fx * d[0] + fy * d[1];
                    let disc = b * b - (fx * fx + fy * fy - rad * rad);
                    if disc >= 0.0 && -b - disc.sqrt() > 0.0 {
                        r = r.min(-b - disc.sqrt());
                    }
                }
                let clearing = r == 6.0;
                ScanPoint { p: [o[0] + r * d[0], o[1] + r * d[1]], ground: clearing }
            })
            .collect();
        seq.integrate(o, &pts);
        // From the test's thread: the parallel walk on the global pool (from a rayon worker
        // the scan would be walked in one task).
        par.integrate(o, &pts);
        assert_same_maps(&seq, &par, 10, 0.8, scan);
    }
    assert_eq!(par.rays_culled(), 0, "the parallel walk leaves nothing out");
    assert!(seq.rays_culled() > 1000, "only {} rays left out", seq.rays_culled());
}

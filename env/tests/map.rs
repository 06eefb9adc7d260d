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

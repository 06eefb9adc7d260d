//! The exact traversal against brute-force references.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;
use sylva_env::grid::{GridSpec, traverse, traverse_skipping};

fn walk<const D: usize>(spec: &GridSpec<D>, o: [f32; D], e: [f32; D]) -> (Vec<[usize; D]>, Vec<bool>) {
    let (mut cells, mut ends) = (Vec::new(), Vec::new());
    traverse(spec, o, e, |lin, c, end| {
        assert_eq!(lin, spec.linear(c));
        cells.push(c);
        ends.push(end);
        true
    });
    (cells, ends)
}

/// Exact reference in f64: all parameters where the segment crosses a grid plane, sorted; the
/// cell of each midpoint between consecutive crossings, inside the grid.
fn reference<const D: usize>(spec: &GridSpec<D>, o: [f32; D], e: [f32; D]) -> Vec<[usize; D]> {
    let o: [f64; D] = o.map(|v| v as f64);
    let e: [f64; D] = e.map(|v| v as f64);
    let mut ts = vec![0.0f64, 1.0];
    for a in 0..D {
        let d = e[a] - o[a];
        if d == 0.0 {
            continue;
        }
        for k in 0..=spec.shape[a] {
            let plane = spec.origin[a] as f64 + k as f64 * spec.res as f64;
            let t = (plane - o[a]) / d;
            if t > 0.0 && t < 1.0 {
                ts.push(t);
            }
        }
    }
    ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut out: Vec<[usize; D]> = Vec::new();
    for w in ts.windows(2) {
        if w[1] - w[0] < 1e-9 {
            continue;
        }
        let t = 0.5 * (w[0] + w[1]);
        let mut c = [0usize; D];
        let mut inside = true;
        for a in 0..D {
            let x = o[a] + t * (e[a] - o[a]);
            let i = ((x - spec.origin[a] as f64) / spec.res as f64).floor();
            if i < 0.0 || i >= spec.shape[a] as f64 {
                inside = false;
            }
            c[a] = i.max(0.0) as usize;
        }
        if inside && out.last() != Some(&c) {
            out.push(c);
        }
    }
    out
}

fn random_point<const D: usize>(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> [f32; D] {
    std::array::from_fn(|_| rng.random_range(lo..hi))
}

fn check_random<const D: usize>(spec: GridSpec<D>, lo: f32, hi: f32, n: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut checked = 0;
    for _ in 0..n {
        let o = random_point::<D>(&mut rng, lo, hi);
        let e = random_point::<D>(&mut rng, lo, hi);
        let (cells, ends) = walk(&spec, o, e);
        let want = reference(&spec, o, e);
        assert_eq!(cells, want, "segment {o:?} -> {e:?}");
        // Face-connected steps, and `is_end` only on the last cell when e is inside.
        for w in cells.windows(2) {
            let dist: usize = (0..D).map(|a| w[0][a].abs_diff(w[1][a])).sum();
            assert_eq!(dist, 1);
        }
        let e_inside = spec.index_of(e).is_some();
        for (k, &end) in ends.iter().enumerate() {
            assert_eq!(end, e_inside && k + 1 == ends.len());
        }
        if e_inside {
            assert_eq!(spec.linear(*cells.last().unwrap()), spec.index_of(e).unwrap());
        }
        checked += !cells.is_empty() as usize;
    }
    assert!(checked > n / 3, "too few segments crossed the grid: {checked}");
}

#[test]
fn traversal_3d_matches_exact_crossings() {
    let spec = GridSpec::new([-1.0, -2.0, 0.0], 0.1, [30, 40, 20]);
    check_random(spec, -3.0, 4.0, 3000, 1);
}

#[test]
fn traversal_2d_matches_exact_crossings() {
    let spec = GridSpec::new([-3.0, 0.0], 0.25, [24, 16]);
    check_random(spec, -5.0, 6.0, 3000, 2);
}

#[test]
fn fine_sampling_never_finds_a_cell_the_traversal_missed() {
    // Brute force the other way round: 20 000 samples per segment.
    let spec = GridSpec::new([0.0, 0.0, 0.0], 0.1, [50, 50, 30]);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..300 {
        let o = random_point::<3>(&mut rng, 0.0, 3.0);
        let e = random_point::<3>(&mut rng, 0.0, 3.0);
        let cells: BTreeSet<usize> = walk(&spec, o, e).0.iter().map(|c| spec.linear(*c)).collect();
        for s in 0..=20_000 {
            let t = s as f32 / 20_000.0;
            let p: [f32; 3] = std::array::from_fn(|a| o[a] + t * (e[a] - o[a]));
            if let Some(i) = spec.index_of(p) {
                assert!(cells.contains(&i), "sample {p:?} of {o:?} -> {e:?} in a cell not traversed");
            }
        }
    }
}

#[test]
fn hand_made_cases() {
    let spec = GridSpec::new([0.0, 0.0], 1.0, [4, 3]);
    // Along x inside one row.
    assert_eq!(walk(&spec, [0.5, 0.5], [3.5, 0.5]).0, vec![[0, 0], [1, 0], [2, 0], [3, 0]]);
    // A diagonal that passes the corner (1, 1) region: (0.2,0.1) → (2.2, 2.3).
    let (c, ends) = walk(&spec, [0.2, 0.1], [2.2, 2.3]);
    assert_eq!(c, reference(&spec, [0.2, 0.1], [2.2, 2.3]));
    assert!(*ends.last().unwrap());
    // Starting outside on the left, ending outside on the right: clipped, no end cell.
    let (c, ends) = walk(&spec, [-5.0, 1.5], [9.0, 1.5]);
    assert_eq!(c, vec![[0, 1], [1, 1], [2, 1], [3, 1]]);
    assert!(ends.iter().all(|e| !e));
    // Entirely outside.
    assert!(walk(&spec, [-5.0, 5.0], [9.0, 5.0]).0.is_empty());
    // A zero-length segment inside: its own cell, which is the end.
    assert_eq!(walk(&spec, [1.5, 1.5], [1.5, 1.5]), (vec![[1, 1]], vec![true]));
    // Stopping early.
    let mut n = 0;
    traverse(&spec, [0.5, 0.5], [3.5, 0.5], |_, _, _| {
        n += 1;
        n < 2
    });
    assert_eq!(n, 2);
}

#[test]
#[allow(clippy::excessive_precision)] // the exact f32 values of the reproduction
fn near_edge_crossing_follows_the_geometry() {
    // Found by the OctoMap comparison: this ray passes 33 µm of path from a voxel edge, after
    // 126 steps. Accumulating boundary parameters in f32 drifted by 30 µm and stepped into
    // (113, 22, 22) instead of (112, 21, 22).
    let spec = GridSpec::new([11.7, -30.0, 0.4], 0.1, [140, 160, 30]);
    let o = [11.752456665039062, -15.153555870056152, 0.4150337874889374];
    let e = [24.93462371826172, -29.975269317626953, 3.0264458656311035];
    let (cells, _) = walk(&spec, o, e);
    assert!(cells.contains(&[112, 21, 22]));
    assert!(!cells.contains(&[113, 22, 22]));
    assert_eq!(cells, reference(&spec, o, e));
}

/// `traverse_skipping` against `traverse` with the skipped blocks' cells filtered out: the
/// same cells (linear index, cell, is_end) in the same order, for random blocks skipped.
fn check_skipping<const D: usize>(spec: GridSpec<D>, lattice: bool, n: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let size = spec.shape[0] as f32 * spec.res;
    let (mut mixed, mut heads) = (0, 0);
    for k in 0..n {
        let bits = 1 + (k % 3) as u32;
        let share = [0.0, 0.5, 0.9, 1.0][k % 4];
        let blocks = spec.shape.map(|s| s.div_ceil(1 << bits));
        let skip_set: Vec<bool> = (0..blocks.iter().product()).map(|_| rng.random_bool(share)).collect();
        let block_index = |b: [usize; D]| (0..D).fold(0, |i, a| i * blocks[a] + b[a]);
        let skip = |i: usize| skip_set[i];
        // On the lattice of cell corners and centres the walk meets exact ties.
        let point = |rng: &mut ChaCha8Rng| -> [f32; D] {
            std::array::from_fn(|a| {
                if lattice {
                    spec.origin[a]
                        + rng.random_range(-4..2 * spec.shape[a] as i32 + 8) as f32 * spec.res / 2.0
                } else {
                    spec.origin[a] + rng.random_range(-0.2 * size..1.2 * size)
                }
            })
        };
        let (o, e) = (point(&mut rng), point(&mut rng));
        let (mut want, mut all) = (Vec::new(), 0);
        traverse(&spec, o, e, |lin, c, end| {
            all += 1;
            if !skip(block_index(c.map(|v| v >> bits))) {
                want.push((lin, c, end));
            }
            true
        });
        let mut got = Vec::new();
        traverse_skipping(&spec, o, e, bits, 0.0, skip, |lin, block, c, end| {
            assert_eq!(block, block_index(c.map(|v| v >> bits)), "the block of {c:?}");
            got.push((lin, c, end));
            true
        });
        assert_eq!(got, want, "segment {o:?} -> {e:?}, blocks of {} cells, {share} skipped", 1 << bits);
        // Started at a head before which the segment crosses skipped blocks only: the nearest
        // point of a visited block, less a margin, or anywhere before that.
        let len = (0..D).map(|a| (e[a] - o[a]).powi(2)).sum::<f32>().sqrt();
        let side = spec.res * (1 << bits) as f32;
        let near = (0..skip_set.len())
            .filter(|&b| !skip_set[b])
            .map(|b| {
                let mut rest = b;
                let mut d2 = 0.0f32;
                for a in (0..D).rev() {
                    let lo = spec.origin[a] + (rest % blocks[a]) as f32 * side;
                    rest /= blocks[a];
                    let gap = (lo - o[a]).max(o[a] - (lo + side)).max(0.0);
                    d2 += gap * gap;
                }
                d2.sqrt()
            })
            .fold(f32::INFINITY, f32::min);
        if len > 0.0 && near > 1e-3 {
            let full = ((near - 1e-3) / len).min(1.0) as f64;
            let head = [full, full * rng.random_range(0.0..1.0)][k % 2];
            heads += (head > 0.0) as usize;
            let mut got = Vec::new();
            traverse_skipping(&spec, o, e, bits, head, skip, |lin, _, c, end| {
                got.push((lin, c, end));
                true
            });
            assert_eq!(got, want, "segment {o:?} -> {e:?} from t = {head}, blocks of {} cells", 1 << bits);
        }
        // Walks that skip some blocks and visit others.
        mixed += (!want.is_empty() && want.len() < all) as usize;
    }
    assert!(mixed > n / 6, "too few walks both skipped and visited: {mixed} of {n}");
    assert!(heads > n / 4, "too few walks started past their head: {heads} of {n}");
}

#[test]
fn skipping_walk_visits_the_walks_cells_outside_skipped_blocks_2d() {
    let spec = GridSpec::new([-3.0, 0.5], 0.1, [60, 44]);
    check_skipping(spec, false, 4000, 4);
    // Cells of a binary size: segments between lattice points meet exact ties.
    check_skipping(GridSpec::new([-3.0, 0.5], 0.25, [60, 44]), true, 4000, 5);
}

#[test]
fn skipping_walk_visits_the_walks_cells_outside_skipped_blocks_3d() {
    let spec = GridSpec::new([0.0, -1.0, 0.2], 0.1, [40, 36, 20]);
    check_skipping(spec, false, 2000, 6);
    check_skipping(GridSpec::new([0.0, -1.0, 0.25], 0.5, [40, 36, 20]), true, 2000, 7);
}

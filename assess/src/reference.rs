//! A reference cloud (a Total Station or TLS scan; SPEC §12.5, thesis §3.1.2 and §3.2.2) turned
//! into the ground-truth grid, and the map measured against it: every cuboid's metrics and term
//! of Q, and how well each no-ground-truth estimate ranks the cuboids by measured quality.

use crate::pipeline::Assessment;
use std::path::Path;
use sylva_core::error::{Error, Result};
use sylva_core::stats::spearman;
use sylva_env::grid::{Grid, GridSpec};
use sylva_env::quality::{CuboidShape, Metrics, QualityConfig, Set, Summary, evaluate, summarize};

/// A rigid transform, row-major 4 × 4 (the last row 0 0 0 1).
pub type Matrix4 = [[f64; 4]; 4];

/// `--reference-transform`: 16 numbers, row-major, separated by commas, spaces, semicolons or
/// line breaks, given inline or as a file holding them; the upper-left 3 × 3 a rotation
/// (orthonormal within 1e-3, determinant +1) and the last row 0 0 0 1.
pub fn parse_transform(text: &str) -> Result<Matrix4> {
    let path = Path::new(text);
    let (body, what) = if path.is_file() {
        (std::fs::read_to_string(path).map_err(|e| Error::user_io(path, e))?, format!("file {text}"))
    } else {
        (text.to_string(), format!("`{text}`"))
    };
    let bad = |m: &str| Error::input(format!("--reference-transform {what}: {m}"));
    let nums: Vec<f64> = body
        .split(|c: char| c == ',' || c == ';' || c.is_whitespace() || c == '[' || c == ']')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| bad("expected 16 finite numbers (a 4 × 4 matrix, row by row)"))?;
    if nums.len() != 16 {
        return Err(bad(&format!("expected 16 numbers (a 4 × 4 matrix, row by row), found {}", nums.len())));
    }
    let m: Matrix4 = std::array::from_fn(|r| std::array::from_fn(|c| nums[4 * r + c]));
    if (0..4).any(|c| (m[3][c] - if c == 3 { 1.0 } else { 0.0 }).abs() > 1e-9) {
        return Err(bad("the last row must be 0 0 0 1"));
    }
    let mut worst: f64 = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|k| m[k][a] * m[k][b]).sum();
            worst = worst.max((dot - if a == b { 1.0 } else { 0.0 }).abs());
        }
    }
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if worst > 1e-3 || det < 0.0 {
        return Err(bad("the upper-left 3 × 3 is not a rotation (orthonormal within 1e-3, determinant +1)"));
    }
    Ok(m)
}

/// `m` applied to each point (in f64).
pub fn transform(points: &mut [[f32; 3]], m: &Matrix4) {
    for p in points {
        let v = p.map(|x| x as f64);
        *p = std::array::from_fn(|r| (m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2] + m[r][3]) as f32);
    }
}

/// The reference rasterized as thesis §3.1.2 says: each point sets its voxel to 1.
pub struct Raster {
    /// The ground truth on the map's grid: 1 where a reference point lies, else 0.
    pub gt: Grid<f32, 3>,
    /// Points read.
    pub points: usize,
    /// Points that set a voxel.
    pub inside: usize,
    /// Points outside the map grid.
    pub outside: usize,
    /// Points below the ground filter height (the map treats such returns as ground, which only
    /// clears space; the reference leaves them out alike).
    pub ground: usize,
    /// Box of the points that set a voxel, map frame.
    pub lo: [f32; 3],
    /// See `lo`.
    pub hi: [f32; 3],
}

/// Rasterize `points` (map frame) on `spec`, leaving out those below `ground_z`.
pub fn rasterize(points: &[[f32; 3]], spec: GridSpec<3>, ground_z: f32) -> Raster {
    let mut gt = Grid::filled(spec, 0.0f32);
    let (mut inside, mut outside, mut ground) = (0, 0, 0);
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in points {
        if p[2] < ground_z {
            ground += 1;
            continue;
        }
        match spec.index_of(*p) {
            Some(i) => {
                gt.data[i] = 1.0;
                inside += 1;
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            None => outside += 1,
        }
    }
    Raster { gt, points: points.len(), inside, outside, ground, lo, hi }
}

/// One cuboid measured against the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasuredCuboid {
    /// Whether the reference occupies a voxel of it (U_occ, else U_empty).
    pub gt_occupied: bool,
    /// Whether the map observed it (SPEC §4); an unobserved cuboid holds the worst values.
    pub observed: bool,
    /// Its metrics (SPEC §5): COV … WD_occ in U_occ, L1 in U_empty.
    pub metrics: Metrics,
    /// Its term of Q (eq 6.5): COV in U_occ, 1 − L1/N in U_empty; None where not observed.
    pub q_term: Option<f64>,
}

/// How well one no-ground-truth estimate ranks a set's cuboids by their measured term of Q.
#[derive(Clone, Debug, PartialEq)]
pub struct Rho {
    /// U_occ or U_empty (by the reference), observed cuboids only.
    pub set: Set,
    /// `predicted`, `-mme` or `-mpv` (higher = better map for each).
    pub estimate: &'static str,
    /// Spearman's ρ; NaN where fewer than two cuboids or a constant column.
    pub rho: f64,
    /// Cuboids with both the estimate and a measured term.
    pub n: usize,
    /// For `-mme` and `-mpv`: the predictor's ρ on the same cuboids (those where the points
    /// are dense enough for MME), so that the two compare on one sample.
    pub predicted_same: Option<f64>,
    /// For `-mme` and `-mpv`: the 95 % paired bootstrap interval of ρ(predicted) − ρ(this
    /// estimate) on the same cuboids (SPEC §12.5); None where fewer than 10 cuboids.
    pub difference: Option<(f64, f64)>,
}

/// The map measured against a reference.
pub struct Measured {
    /// What rasterizing the reference did.
    pub raster: Raster,
    /// Per cuboid, aligned with `Assessment::cuboids`; None outside the reference's box.
    pub cuboids: Vec<Option<MeasuredCuboid>>,
    /// Q and its parts over the cuboids in the reference's box (eq 6.5).
    pub summary: Summary,
    /// Spearman ρ of each estimate, U_occ then U_empty.
    pub rho: Vec<Rho>,
}

/// Measure assessment `a` against `reference` (map frame): rasterize it on the map's grid,
/// evaluate every cuboid inside the box of the reference points that fell in the map (outside
/// it the reference says nothing), and rank-correlate the estimates with the measured terms.
/// A reference with no point inside the map is an error.
pub fn measure(
    a: &Assessment,
    reference: &[[f32; 3]],
    ground_z: f32,
    cfg: &QualityConfig,
    label: &str,
) -> Result<Measured> {
    let spec = a.map.spec;
    let raster = rasterize(reference, spec, ground_z);
    if raster.inside == 0 {
        let (lo, hi) = bounds(reference);
        let top = spec.max_corner();
        return Err(Error::input(format!(
            "--reference {label}: none of its {} points lies in the map (map box ({:.1}, {:.1}, {:.1})–({:.1}, {:.1}, {:.1}) m, reference box ({:.1}, {:.1}, {:.1})–({:.1}, {:.1}, {:.1}) m{}); give it in the map frame or pass --reference-transform",
            reference.len(),
            spec.origin[0],
            spec.origin[1],
            spec.origin[2],
            top[0],
            top[1],
            top[2],
            lo[0],
            lo[1],
            lo[2],
            hi[0],
            hi[1],
            hi[2],
            if raster.ground > 0 {
                format!(", {} points below the ground filter", raster.ground)
            } else {
                String::new()
            }
        )));
    }
    let sspec = a.stats.spec;
    let n = (sspec.res / spec.res).round() as usize;
    let (clo, chi) = (sspec.cell_of(raster.lo), sspec.cell_of(raster.hi));
    // The assessment's rows are the region of interest; the reference's box narrows it.
    let mut listed = vec![false; sspec.len()];
    for r in &a.cuboids {
        listed[sspec.linear(r.ijk)] = true;
    }
    let keep = |c: &[usize; 3]| {
        listed[sspec.linear(*c)] && (0..3).all(|k| c[k] as i64 >= clo[k] && c[k] as i64 <= chi[k])
    };
    let rec = Grid { spec, data: a.map.probabilities_iter().collect() };
    let cubs = evaluate(&rec, &raster.gt, n, cfg, keep);
    let side = [n; 3];
    let shape = CuboidShape { shape: &side, res: sylva_env::grid::decimal_f64(spec.res) };
    let summary = summarize(&cubs, shape.len(), shape.worst_ahd());
    let voxels = shape.len() as f64;
    let mut by_index = vec![None; sspec.len()];
    for c in &cubs {
        let q_term = c.observed.then(|| sylva_env::quality::q_term(c.set, &c.metrics, voxels));
        by_index[sspec.linear([c.index[0], c.index[1], c.index[2]])] = Some(MeasuredCuboid {
            gt_occupied: c.set == Set::Occ,
            observed: c.observed,
            metrics: c.metrics,
            q_term,
        });
    }
    let cuboids: Vec<Option<MeasuredCuboid>> =
        a.cuboids.iter().map(|r| by_index[sspec.linear(r.ijk)].take()).collect();
    let mut rho = Vec::new();
    for set in [Set::Occ, Set::Empty] {
        type Get = fn(&crate::pipeline::CuboidRow) -> Option<f64>;
        let estimates: [(&'static str, Get); 3] = [
            ("predicted", |r| r.predicted.map(f64::from)),
            ("-mme", |r| r.mme.map(|v| -v)),
            ("-mpv", |r| r.mpv.map(|v| -v)),
        ];
        for (estimate, get) in estimates {
            let mut xs = Vec::new();
            let mut ys = Vec::new();
            let mut ps = Vec::new();
            for (row, m) in a.cuboids.iter().zip(&cuboids) {
                let Some(m) = m.as_ref().filter(|m| m.gt_occupied == (set == Set::Occ)) else { continue };
                if let (Some(x), Some(y), Some(p)) = (get(row), m.q_term, row.predicted) {
                    xs.push(x);
                    ys.push(y);
                    ps.push(p as f64);
                }
            }
            let other = estimate != "predicted";
            let predicted_same = other.then(|| spearman(&ps, &ys));
            let difference = (other && xs.len() >= 10).then(|| paired_interval(&ps, &xs, &ys));
            rho.push(Rho { set, estimate, rho: spearman(&xs, &ys), n: xs.len(), predicted_same, difference });
        }
    }
    Ok(Measured { raster, cuboids, summary, rho })
}

/// The 95 % percentile interval of ρ(a, y) − ρ(b, y) over 2,000 resamples of the cuboids with
/// replacement (seeded: the same data give the same interval); resamples where either ρ is
/// undefined are left out.
fn paired_interval(a: &[f64], b: &[f64], y: &[f64]) -> (f64, f64) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5EA4_3A11);
    let n = y.len();
    let (mut ra, mut rb, mut ry) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut d: Vec<f64> = (0..2000)
        .filter_map(|_| {
            for k in 0..n {
                let i = rng.random_range(0..n);
                (ra[k], rb[k], ry[k]) = (a[i], b[i], y[i]);
            }
            let v = spearman(&ra, &ry) - spearman(&rb, &ry);
            v.is_finite().then_some(v)
        })
        .collect();
    if d.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    d.sort_by(|x, y| x.total_cmp(y));
    let at = |q: f64| d[((q * (d.len() - 1) as f64).round() as usize).min(d.len() - 1)];
    (at(0.025), at(0.975))
}

fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    points.iter().fold(([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]), |(mut lo, mut hi), p| {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
        (lo, hi)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_must_be_rigid() {
        let m = parse_transform("0,-1,0,1; 1,0,0,2; 0,0,1,3; 0,0,0,1").unwrap();
        let mut p = [[1.0f32, 0.0, 0.0]];
        transform(&mut p, &m);
        assert_eq!(p, [[1.0, 3.0, 3.0]]);
        for bad in [
            "1,0,0",
            "2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1",
            "1,0,0,0,0,1,0,0,0,0,1,0,0,0,1,1",
            "-1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1",
        ] {
            let e = parse_transform(bad).unwrap_err().to_string();
            assert!(e.starts_with("--reference-transform `"), "{e}");
        }
    }

    #[test]
    fn the_paired_interval_of_a_perfect_and_a_reversed_ranking_is_two() {
        let y: Vec<f64> = (0..30).map(|i| (i * 7 % 30) as f64).collect();
        let b: Vec<f64> = y.iter().map(|v| -v).collect();
        assert_eq!(paired_interval(&y, &b, &y), (2.0, 2.0));
        // Two equal estimates: every resample's difference is 0.
        assert_eq!(paired_interval(&y, &y, &y), (0.0, 0.0));
    }

    #[test]
    fn rasterizing_sets_the_voxel_of_each_point_above_the_ground() {
        let spec = GridSpec::new([0.0; 3], 0.5, [2, 2, 2]);
        let r = rasterize(&[[0.1, 0.1, 0.6], [0.9, 0.2, 0.7], [0.1, 0.1, 0.05], [3.0, 0.0, 0.5]], spec, 0.1);
        assert_eq!((r.points, r.inside, r.ground, r.outside), (4, 2, 1, 1));
        let marked: Vec<usize> = (0..8).filter(|&i| r.gt.data[i] == 1.0).collect();
        assert_eq!(marked, vec![spec.linear([0, 0, 1]), spec.linear([1, 0, 1])]);
        assert_eq!((r.lo, r.hi), ([0.1, 0.1, 0.6], [0.9, 0.2, 0.7]));
    }
}

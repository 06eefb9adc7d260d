//! Mean Map Entropy and Mean Plane Variance (SPEC §12.2; Razlaw, Droeschel, Holz & Behnke,
//! "Evaluation of registration methods for sparse 3D laser scans", ECMR 2015): the measures of
//! a point-cloud map without a reference that MapEval and AIS-Bonn's pointcloud_evaluation_tool
//! report, here per point so that `assess` can average them per cuboid beside the predictor.
//!
//! The neighbours of a point are found in a grid of cubic cells of half the search radius (a
//! point's neighbours lie in the 5 × 5 × 5 cells around its own), kept as the points sorted by
//! cell, one array per axis: a fixed-radius search over a whole cloud, where every point is
//! also a query, needs no tree.
//! Measured on 10⁶ points against kiddo's `ImmutableKdTree` (`within(..).unsorted()`), one
//! thread: 7.4 s against 41 s at ~700 neighbours a point, 0.46 s against 7.7 s at ~30
//! (docs/choices.md).

use glamx::{DMat3, DSymmetricEigen3, DVec3};
use rayon::prelude::*;
use sylva_core::error::{Result, check_range};

/// The neighbourhood of MME and MPV (SPEC §12.2).
#[derive(Clone, Debug, PartialEq)]
pub struct EntropyConfig {
    /// Search radius r, metres: the neighbours of p are the points q with |q − p| ≤ r (p itself
    /// included). Razlaw et al. and MapEval use 0.3 m.
    pub radius: f64,
    /// The fewest neighbours (p included) for which a point gets values; points with fewer are
    /// skipped.
    pub min_neighbours: usize,
}

impl Default for EntropyConfig {
    fn default() -> Self {
        EntropyConfig { radius: 0.3, min_neighbours: 15 }
    }
}

impl EntropyConfig {
    /// Ranges: 0.01 ≤ radius ≤ 10 m, 4 ≤ min_neighbours ≤ 100,000 (four points are the fewest
    /// that can span a volume). `source` names the flag group or file in the message.
    pub fn validate(&self, source: &str) -> Result<()> {
        check_range(source, "radius", self.radius, 0.01, 10.0)?;
        check_range(source, "min_neighbours", self.min_neighbours, 4, 100_000)
    }
}

/// Per-point entropy and plane variance, in the order of the input points.
#[derive(Clone, Debug, PartialEq)]
pub struct PointEntropy {
    /// h(p) = ½ ln det(2πe Σ(p)); NaN where p is skipped (too few neighbours, not finite) or
    /// det Σ(p) ≤ 0 (its neighbours lie in a plane or on a line).
    pub entropy: Vec<f64>,
    /// v(p) = the smallest eigenvalue of Σ(p), m²; NaN where p is skipped.
    pub plane_variance: Vec<f64>,
}

impl PointEntropy {
    /// Mean Map Entropy: the mean of the defined h(p); `None` where none is.
    pub fn mme(&self) -> Option<f64> {
        mean_defined(&self.entropy)
    }

    /// Mean Plane Variance: the mean of the defined v(p); `None` where none is.
    pub fn mpv(&self) -> Option<f64> {
        mean_defined(&self.plane_variance)
    }
}

fn mean_defined(v: &[f64]) -> Option<f64> {
    let (sum, n) = v.iter().filter(|x| !x.is_nan()).fold((0.0, 0usize), |(s, n), &x| (s + x, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Σ(p) of SPEC §12.2 from its neighbours' offsets d = q − p: the covariance normalised by the
/// count (PCL's `computeCovarianceMatrixNormalized`, which the reference tools call), Σ =
/// (1/n) Σ d dᵀ − μ μᵀ with μ = (1/n) Σ d. Offsets from p keep the sums small (|d| ≤ r).
#[derive(Clone, Copy, Default)]
struct Moments {
    n: usize,
    s1: [f64; 3],
    /// xx, yy, zz, xy, xz, yz.
    s2: [f64; 6],
}

impl Moments {
    /// Add the candidates `xs, ys, zs` within √`r2` of `p`: the offsets and their squared length
    /// in f32, as PCL's radius search computes them, the sums in f64.
    fn add_within(&mut self, xs: &[f32], ys: &[f32], zs: &[f32], p: [f32; 3], r2: f32) {
        for ((&x, &y), &z) in xs.iter().zip(ys).zip(zs) {
            let (dx, dy, dz) = (x - p[0], y - p[1], z - p[2]);
            if dx * dx + dy * dy + dz * dz <= r2 {
                let (dx, dy, dz) = (dx as f64, dy as f64, dz as f64);
                self.n += 1;
                self.s1[0] += dx;
                self.s1[1] += dy;
                self.s1[2] += dz;
                self.s2[0] += dx * dx;
                self.s2[1] += dy * dy;
                self.s2[2] += dz * dz;
                self.s2[3] += dx * dy;
                self.s2[4] += dx * dz;
                self.s2[5] += dy * dz;
            }
        }
    }

    /// (h, v) of SPEC §12.2.
    fn values(&self, min_neighbours: usize) -> (f64, f64) {
        if self.n < min_neighbours {
            return (f64::NAN, f64::NAN);
        }
        let n = self.n as f64;
        let m = self.s1.map(|s| s / n);
        let c = |k: usize, a: usize, b: usize| self.s2[k] / n - m[a] * m[b];
        let (xx, yy, zz) = (c(0, 0, 0), c(1, 1, 1), c(2, 2, 2));
        let (xy, xz, yz) = (c(3, 0, 1), c(4, 0, 2), c(5, 1, 2));
        let cov = DMat3::from_cols(DVec3::new(xx, xy, xz), DVec3::new(xy, yy, yz), DVec3::new(xz, yz, zz));
        // Σ is positive semi-definite; rounding can leave its smallest eigenvalue a hair below 0.
        let v = DSymmetricEigen3::eigenvalues(cov).x.max(0.0);
        let det = (2.0 * std::f64::consts::PI * std::f64::consts::E).powi(3) * cov.determinant();
        let h = if det > 0.0 && det.is_finite() { 0.5 * det.ln() } else { f64::NAN };
        (h, v)
    }
}

/// Cells per radius: a cell of r / SPLIT leaves a neighbourhood of (2·SPLIT + 1)³ cells, whose
/// candidates cover less volume around the ball than 3³ cells of r do.
const SPLIT: u32 = 2;

/// h(p) and v(p) for every point of `points` (map frame, metres), in parallel; the result does
/// not depend on the number of threads. Non-finite points are skipped (NaN) and are nobody's
/// neighbour.
pub fn point_entropy(points: &[[f32; 3]], cfg: &EntropyConfig) -> PointEntropy {
    let n = points.len();
    let mut entropy = vec![f64::NAN; n];
    let mut plane_variance = vec![f64::NAN; n];
    let finite: Vec<u32> =
        (0..n as u32).filter(|&i| points[i as usize].iter().all(|c| c.is_finite())).collect();
    if finite.is_empty() {
        return PointEntropy { entropy, plane_variance };
    }
    let cell_size = cfg.radius / SPLIT as f64;
    let mut lo = [f64::INFINITY; 3];
    for &i in &finite {
        for a in 0..3 {
            lo[a] = lo[a].min(points[i as usize][a] as f64);
        }
    }
    // Cell (k, j, i) of a point, z first so that a row of cells along x is one key range.
    let cell = |p: &[f32; 3]| -> [u32; 3] {
        let c = |a: usize| {
            (((p[a] as f64 - lo[a]) / cell_size).floor() as u64).min(u32::MAX as u64 - 2 * SPLIT as u64)
                as u32
        };
        [c(2), c(1), c(0)]
    };
    let mut order: Vec<([u32; 3], u32)> = finite.iter().map(|&i| (cell(&points[i as usize]), i)).collect();
    order.par_sort_unstable();
    let keys: Vec<[u32; 3]> = order.iter().map(|o| o.0).collect();
    let axis = |a: usize| -> Vec<f32> { order.iter().map(|o| points[o.1 as usize][a]).collect() };
    let (xs, ys, zs) = (axis(0), axis(1), axis(2));
    // Runs of one cell: [start, end) in the sorted order.
    let mut runs = Vec::new();
    let mut start = 0;
    for s in 1..=keys.len() {
        if s == keys.len() || keys[s] != keys[start] {
            runs.push((start, s));
            start = s;
        }
    }
    let r2 = (cfg.radius * cfg.radius) as f32;
    const ROWS: usize = ((2 * SPLIT + 1) * (2 * SPLIT + 1)) as usize;
    let per_run: Vec<Vec<(f64, f64)>> = runs
        .par_iter()
        .map(|&(a, b)| {
            let [k, j, i] = keys[a];
            let mut ranges = [(0usize, 0usize); ROWS];
            let mut m = 0;
            for kk in k.saturating_sub(SPLIT)..=k + SPLIT {
                for jj in j.saturating_sub(SPLIT)..=j + SPLIT {
                    let first = [kk, jj, i.saturating_sub(SPLIT)];
                    let last = [kk, jj, i + SPLIT];
                    let s = keys.partition_point(|x| *x < first);
                    let e = s + keys[s..].partition_point(|x| *x <= last);
                    if e > s {
                        ranges[m] = (s, e);
                        m += 1;
                    }
                }
            }
            (a..b)
                .map(|q| {
                    let p = [xs[q], ys[q], zs[q]];
                    let mut mo = Moments::default();
                    for &(s, e) in &ranges[..m] {
                        mo.add_within(&xs[s..e], &ys[s..e], &zs[s..e], p, r2);
                    }
                    mo.values(cfg.min_neighbours)
                })
                .collect()
        })
        .collect();
    for (o, (h, v)) in order.iter().zip(per_run.into_iter().flatten()) {
        entropy[o.1 as usize] = h;
        plane_variance[o.1 as usize] = v;
    }
    PointEntropy { entropy, plane_variance }
}

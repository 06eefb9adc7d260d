//! Mean Map Entropy and Mean Plane Variance (SPEC §12.2; Razlaw, Droeschel, Holz & Behnke,
//! "Evaluation of registration methods for sparse 3D laser scans", ECMR 2015): the measures of
//! a point-cloud map without a reference that MapEval and AIS-Bonn's pointcloud_evaluation_tool
//! report, summed per bin (a cuboid of `assess`) beside the map's own means.
//!
//! The neighbours of a point are found in a grid of cubic cells of half the search radius (a
//! point's neighbours lie in the 5 × 5 × 5 cells around its own): the cloud is sorted by cell
//! in place, so a fixed-radius search over a whole cloud, where every point is also a query,
//! needs no tree and no memory beyond the points and one index per occupied cell.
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

/// The points of a set and the sums of their defined h(p) and v(p).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EntropySums {
    /// Points in the set, with or without values.
    pub points: usize,
    /// Points with a defined h(p), and the sum of those h(p).
    pub n_entropy: usize,
    /// See `n_entropy`.
    pub sum_entropy: f64,
    /// Points with a defined v(p), and the sum of those v(p).
    pub n_plane_variance: usize,
    /// See `n_plane_variance`.
    pub sum_plane_variance: f64,
}

impl EntropySums {
    fn add(&mut self, (h, v): (f64, f64)) {
        self.points += 1;
        if !h.is_nan() {
            self.n_entropy += 1;
            self.sum_entropy += h;
        }
        if !v.is_nan() {
            self.n_plane_variance += 1;
            self.sum_plane_variance += v;
        }
    }

    fn merge(&mut self, o: &EntropySums) {
        self.points += o.points;
        self.n_entropy += o.n_entropy;
        self.sum_entropy += o.sum_entropy;
        self.n_plane_variance += o.n_plane_variance;
        self.sum_plane_variance += o.sum_plane_variance;
    }

    /// The mean of the defined h(p) (the set's MME); `None` where none is.
    pub fn mme(&self) -> Option<f64> {
        (self.n_entropy > 0).then(|| self.sum_entropy / self.n_entropy as f64)
    }

    /// The mean of the defined v(p) (the set's MPV); `None` where none is.
    pub fn mpv(&self) -> Option<f64> {
        (self.n_plane_variance > 0).then(|| self.sum_plane_variance / self.n_plane_variance as f64)
    }
}

/// MME and MPV per bin and over the whole cloud.
#[derive(Clone, Debug, PartialEq)]
pub struct BinnedEntropy {
    /// One entry per bin.
    pub bins: Vec<EntropySums>,
    /// Every point, binned or not (the map's MME and MPV).
    pub total: EntropySums,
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
    /// Add the candidates `qs` within √`r2` of `p`: the offsets and their squared length in f32,
    /// as PCL's radius search computes them, the sums in f64.
    fn add_within(&mut self, qs: &[[f32; 3]], p: [f32; 3], r2: f32) {
        for q in qs {
            let (dx, dy, dz) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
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

fn finite(p: &[f32; 3]) -> bool {
    p.iter().all(|c| c.is_finite())
}

/// Sorts `points` in place, finite points by cell (z, y, x rows) and then by their bits (so
/// the order, and every sum, depends on the set of points alone), non-finite points last; then
/// calls `visit` on each cell's points with their (h, v), in parallel,, and returns its results
/// in cell order. The results do not depend on the number of threads.
fn each_cell<T: Send>(
    points: &mut [[f32; 3]],
    cfg: &EntropyConfig,
    visit: impl Fn(&[[f32; 3]], &[(f64, f64)]) -> T + Sync,
) -> Vec<T> {
    let cell_size = cfg.radius / SPLIT as f64;
    let mut lo = [f64::INFINITY; 3];
    for p in points.iter().filter(|p| finite(p)) {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a] as f64);
        }
    }
    // Cell (k, j, i) of a point, z first so that a row of cells along x is one key range.
    let cell = |p: &[f32; 3]| -> [u32; 3] {
        if !finite(p) {
            return [u32::MAX; 3];
        }
        // p ≥ lo: the cast's truncation is the floor.
        let c = |a: usize| {
            (((p[a] as f64 - lo[a]) / cell_size) as u64).min(u32::MAX as u64 - 2 * SPLIT as u64) as u32
        };
        [c(2), c(1), c(0)]
    };
    let bits = |p: &[f32; 3]| p.map(f32::to_bits);
    points.par_sort_unstable_by(|a, b| cell(a).cmp(&cell(b)).then_with(|| bits(a).cmp(&bits(b))));
    let pts = &points[..points.partition_point(finite)];
    // Each cell and its first point, then the end.
    let mut cells: Vec<([u32; 3], u32)> = Vec::new();
    for (s, p) in pts.iter().enumerate() {
        let c = cell(p);
        if cells.last().is_none_or(|l| l.0 != c) {
            cells.push((c, s as u32));
        }
    }
    let n_cells = cells.len();
    cells.push(([u32::MAX; 3], pts.len() as u32));
    let first_at_or_after =
        |key: [u32; 3]| -> usize { cells[cells[..n_cells].partition_point(|c| c.0 < key)].1 as usize };
    let r2 = (cfg.radius * cfg.radius) as f32;
    const ROWS: usize = ((2 * SPLIT + 1) * (2 * SPLIT + 1)) as usize;
    cells
        .par_windows(2)
        .map_init(Vec::new, |values, w| {
            let (a, b) = (w[0].1 as usize, w[1].1 as usize);
            let [k, j, i] = w[0].0;
            let mut ranges = [(0usize, 0usize); ROWS];
            let mut m = 0;
            for kk in k.saturating_sub(SPLIT)..=k + SPLIT {
                for jj in j.saturating_sub(SPLIT)..=j + SPLIT {
                    let s = first_at_or_after([kk, jj, i.saturating_sub(SPLIT)]);
                    let e = first_at_or_after([kk, jj, i + SPLIT + 1]);
                    if e > s {
                        ranges[m] = (s, e);
                        m += 1;
                    }
                }
            }
            values.clear();
            values.extend(pts[a..b].iter().map(|&p| {
                let mut mo = Moments::default();
                for &(s, e) in &ranges[..m] {
                    mo.add_within(&pts[s..e], p, r2);
                }
                mo.values(cfg.min_neighbours)
            }));
            visit(&pts[a..b], values)
        })
        .collect()
}

/// h(p) and v(p) for every point of `points` (map frame, metres), in the input order: for
/// inspection and tests (`binned_entropy` is what `assess` runs). Non-finite points are
/// skipped (NaN) and are nobody's neighbour.
pub fn point_entropy(points: &[[f32; 3]], cfg: &EntropyConfig) -> PointEntropy {
    let mut sorted = points.to_vec();
    let cells = each_cell(&mut sorted, cfg, |pts, values| {
        pts.iter().zip(values).map(|(p, &hv)| (p.map(f32::to_bits), hv)).collect::<Vec<_>>()
    });
    // Equal points have equal neighbourhoods, so their values are one.
    let of: std::collections::HashMap<[u32; 3], (f64, f64)> = cells.into_iter().flatten().collect();
    let value = |p: &[f32; 3]| of.get(&p.map(f32::to_bits)).copied().unwrap_or((f64::NAN, f64::NAN));
    let (entropy, plane_variance) = points.iter().map(value).unzip();
    PointEntropy { entropy, plane_variance }
}

/// MME and MPV (SPEC §12.2) of `points` (map frame, metres) per bin — `bin` gives a point's
/// bin, one of `bins`, or none — and over every point. `points` is left sorted by cell: the
/// search needs no copy of the cloud. The sums run in an order fixed by the set of points, so
/// the result depends neither on the input order nor on the number of threads. Non-finite
/// points get no values and are nobody's neighbour.
pub fn binned_entropy(
    points: &mut [[f32; 3]],
    cfg: &EntropyConfig,
    bins: usize,
    bin: impl Fn(&[f32; 3]) -> Option<usize> + Sync,
) -> BinnedEntropy {
    // Per cell: its sums, split by bin (a cell lies in one bin or a few).
    let cells = each_cell(points, cfg, |pts, values| {
        let mut total = EntropySums::default();
        let mut split: Vec<(usize, EntropySums)> = Vec::new();
        for (p, &hv) in pts.iter().zip(values) {
            total.add(hv);
            if let Some(b) = bin(p) {
                match split.iter_mut().find(|s| s.0 == b) {
                    Some(s) => s.1.add(hv),
                    None => {
                        let mut s = EntropySums::default();
                        s.add(hv);
                        split.push((b, s));
                    }
                }
            }
        }
        (total, split)
    });
    let mut out = BinnedEntropy { bins: vec![EntropySums::default(); bins], total: EntropySums::default() };
    for (total, split) in &cells {
        out.total.merge(total);
        for (b, s) in split {
            out.bins[*b].merge(s);
        }
    }
    for p in points.iter().filter(|p| !finite(p)) {
        out.total.points += 1;
        if let Some(b) = bin(p) {
            out.bins[b].points += 1;
        }
    }
    out
}

//! Viewpoint statistics per cuboid (SPEC §7, thesis §5.2.1, eq 5.1–5.5), 2D and 3D.

use crate::grid::{GridSpec, ScanPoint, drain_marks, marks_fit, sequential, traverse, with_marks};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Azimuth sectors of Ω (SPEC §7: m = 32).
pub const SECTORS: u32 = 32;

/// Cells of a row observed together (`ViewpointStats::observe_run`).
const RUN: usize = 64;

/// The statistics of one cell, as reported (eq 5.1–5.5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Default)]
pub struct CellStats {
    /// Times the cell was observed, at most once per scan (eq 5.1).
    pub n_obs: u32,
    /// Closest viewpoint distance; `f32::INFINITY` if never seen.
    pub r_min: f32,
    /// Number of the `SECTORS` azimuth sectors it was seen from: popcount(Ω) (eq 5.3).
    pub n_omega: u32,
    /// Spread of the viewing directions, 1 − R/k (eq 5.4–5.5); 0 when n_obs ≤ 1.
    pub sigma_theta: f32,
}

/// Means of (n_obs, n_Ω, σ_θ) over the observed cells (n_obs > 0), and their count.
pub fn observed_means(cells: &[CellStats]) -> ([f64; 3], usize) {
    let seen: Vec<&CellStats> = cells.iter().filter(|s| s.n_obs > 0).collect();
    let n = seen.len().max(1) as f64;
    let mut m = [0.0; 3];
    for s in &seen {
        m[0] += s.n_obs as f64 / n;
        m[1] += s.n_omega as f64 / n;
        m[2] += s.sigma_theta as f64 / n;
    }
    (m, seen.len())
}

/// Statistics grid aligned with the cuboid grid (one cell = one cuboid).
///
/// Per scan, each cell crossed by a ray is updated once with the viewpoint O and its centre C.
/// The update depends only on (O, C), so whichever ray claims the cell first (per-cell stamp,
/// as in the map) gives the same result for any thread count.
pub struct ViewpointStats<const D: usize> {
    /// The statistics grid: one cell per cuboid, sharing the map's origin (SPEC §4, §7).
    pub spec: GridSpec<D>,
    n_obs: Vec<AtomicU32>,
    r_min: Vec<AtomicU32>,
    omega: Vec<AtomicU32>,
    sum_u: Vec<[AtomicU32; D]>,
    /// The scan that last claimed each cell, for the parallel walk's first-ray-observes rule.
    stamp: Vec<AtomicU32>,
    epoch: u32,
    rays_per_task: usize,
}

impl<const D: usize> Clone for ViewpointStats<D> {
    fn clone(&self) -> Self {
        use crate::grid::copy_atomics;
        ViewpointStats {
            spec: self.spec,
            n_obs: copy_atomics(&self.n_obs),
            r_min: copy_atomics(&self.r_min),
            omega: copy_atomics(&self.omega),
            sum_u: self
                .sum_u
                .iter()
                .map(|u| std::array::from_fn(|a| AtomicU32::new(u[a].load(Relaxed))))
                .collect(),
            stamp: copy_atomics(&self.stamp),
            epoch: self.epoch,
            rays_per_task: self.rays_per_task,
        }
    }

    fn clone_from(&mut self, src: &Self) {
        use crate::grid::copy_atomics_into;
        if self.sum_u.len() != src.sum_u.len() {
            *self = src.clone();
            return;
        }
        self.spec = src.spec;
        copy_atomics_into(&mut self.n_obs, &src.n_obs);
        copy_atomics_into(&mut self.r_min, &src.r_min);
        copy_atomics_into(&mut self.omega, &src.omega);
        for (d, s) in self.sum_u.iter_mut().zip(&src.sum_u) {
            for a in 0..D {
                *d[a].get_mut() = s[a].load(Relaxed);
            }
        }
        copy_atomics_into(&mut self.stamp, &src.stamp);
        self.epoch = src.epoch;
        self.rays_per_task = src.rays_per_task;
    }
}

fn atomic_f32(v: f32) -> AtomicU32 {
    AtomicU32::new(v.to_bits())
}

#[inline]
fn load_f32(a: &AtomicU32) -> f32 {
    f32::from_bits(a.load(Relaxed))
}

/// Ω sector of the viewpoint O seen from C (eq 5.3): ⌊(θ + π)·m/2π⌋ mod m, with θ = `atan2f`.
///
/// `atan2f` is a library call and the statistics take one per observed cell per scan. Without
/// it: in the octant of (dx, dy), the ratio of the smaller to the larger |component| against
/// tan(kπ/16) gives the sector by symmetry, wherever the direction is more than ~10⁻⁴ rad from
/// a sector boundary, where the `atan2f` formula (off by ~10⁻⁶ rad at most) cannot disagree;
/// nearer (axes and exact diagonals from cell centres, ~10⁻⁴ of directions) the formula itself
/// decides. Same result as the formula everywhere (tests check both). For m = 32 only.
#[inline]
pub fn sector(dx: f32, dy: f32) -> u32 {
    const _: () = assert!(SECTORS == 32, "the octant split assumes 4 sectors per octant");
    // tan(kπ/16), k = 1, 2, 3.
    const TAN: [f64; 3] = [0.198_912_367_379_658, 0.414_213_562_373_095, 0.668_178_637_919_299];
    const MARGIN: f64 = 1e-4;
    let (x, y) = (dx as f64, dy as f64);
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    let m = MARGIN * hi;
    let mut n = 0u32; // boundaries below: the angle from the nearer axis is in (nπ/16, (n+1)π/16)
    let mut near = lo <= m || hi - lo <= m; // the axis or the diagonal (also (0, 0))
    for t in TAN {
        let d = lo - hi * t;
        near |= d.abs() <= m;
        n += (d > 0.0) as u32;
    }
    if near {
        return sector_by_atan2f(dx, dy);
    }
    // n counts from the x axis (a = angle from it, in sectors: n < a < n + 1) or the y axis.
    let n = if ax >= ay { n } else { 7 - n };
    match (x >= 0.0, y >= 0.0) {
        (true, true) => 16 + n,
        (false, true) => 31 - n,
        (false, false) => n,
        (true, false) => 15 - n,
    }
}

/// The sector formula of eq 5.3 with `atan2f` (what `sector` equals).
pub fn sector_by_atan2f(dx: f32, dy: f32) -> u32 {
    let theta = dy.atan2(dx);
    let s = (theta + std::f32::consts::PI) * SECTORS as f32 / std::f32::consts::TAU;
    crate::grid::floor_i64(s as f64).rem_euclid(SECTORS as i64) as u32
}

impl<const D: usize> ViewpointStats<D> {
    /// Statistics over `spec` with nothing observed yet (r_min = +∞); `rays_per_task` only sets the
    /// parallel split of `integrate` (results do not depend on it).
    pub fn new(spec: GridSpec<D>, rays_per_task: usize) -> Self {
        let n = spec.len();
        ViewpointStats {
            n_obs: (0..n).map(|_| AtomicU32::new(0)).collect(),
            r_min: (0..n).map(|_| atomic_f32(f32::INFINITY)).collect(),
            omega: (0..n).map(|_| AtomicU32::new(0)).collect(),
            sum_u: (0..n).map(|_| std::array::from_fn(|_| atomic_f32(0.0))).collect(),
            stamp: (0..n).map(|_| AtomicU32::new(0)).collect(),
            epoch: 0,
            rays_per_task,
            spec,
        }
    }

    /// Statistics over `spec` holding `cells` (grid index and its statistics, as `stats.csv`
    /// lists them): for reading a saved map back (`sylva plan`). Each cell's `get` returns its
    /// statistics bit for bit: Ω holds n_Ω sectors, and Σu a vector whose length gives σ_θ
    /// exactly (searched among the f32 neighbours of k(1 − σ_θ)). Errors name the first cell
    /// that cannot be held (an index outside the grid, n_Ω above the sectors, σ_θ outside
    /// [0, 1] or not reachable with its n_obs).
    pub fn from_cells(
        spec: GridSpec<D>,
        rays_per_task: usize,
        cells: &[([usize; D], CellStats)],
    ) -> std::result::Result<Self, String> {
        let s = Self::new(spec, rays_per_task);
        for (c, v) in cells {
            if (0..D).any(|a| c[a] >= spec.shape[a]) {
                return Err(format!("cuboid {c:?} lies outside the {:?} cuboid grid", spec.shape));
            }
            if v.n_omega > u32::BITS || !(0.0..=1.0).contains(&v.sigma_theta) || v.r_min.is_nan() {
                return Err(format!(
                    "cuboid {c:?}: n_omega {} (at most {}), sigma_theta {} (0 ..= 1), r_min {}",
                    v.n_omega,
                    u32::BITS,
                    v.sigma_theta,
                    v.r_min
                ));
            }
            let i = spec.linear(*c);
            s.n_obs[i].store(v.n_obs, Relaxed);
            s.r_min[i].store(v.r_min.to_bits(), Relaxed);
            s.omega[i].store(if v.n_omega == 32 { u32::MAX } else { (1u32 << v.n_omega) - 1 }, Relaxed);
            if v.n_obs > 1 {
                let k = v.n_obs as f32;
                let sigma = |r: f32| (1.0 - r / k).max(0.0);
                let mut r = k * (1.0 - v.sigma_theta);
                // sqrt(r²) = r in binary floating point, so Σu = (r, 0, 0) gives get's R = r.
                let found = (0..64).find_map(|n: i32| {
                    [n, -n]
                        .into_iter()
                        .map(|d| f32::from_bits((r.to_bits() as i32 + d).max(0) as u32))
                        .find(|&c| c.is_finite() && (c * c).sqrt() == c && sigma(c) == v.sigma_theta)
                });
                r = found.ok_or_else(|| {
                    format!(
                        "cuboid {c:?}: sigma_theta {} with n_obs {} is not 1 − R/k of any R",
                        v.sigma_theta, v.n_obs
                    )
                })?;
                s.sum_u[i][0].store(r.to_bits(), Relaxed);
            }
            if s.get(i) != *v {
                return Err(format!("cuboid {c:?}: {v:?} cannot be held ({:?})", s.get(i)));
            }
        }
        Ok(s)
    }

    /// Update with one scan: the rays from `origin` to every returned point. A scan small
    /// enough for one task (a 2D lidar), or any scan on a rayon worker (`grid::sequential`),
    /// marks the crossed cells and then observes each once,
    /// in index order (`grid::with_marks`); a larger one walks its rays in parallel chunks,
    /// the first ray to reach a cell (per-cell stamp) observing it. Same result either way.
    pub fn integrate(&mut self, origin: [f32; D], points: &[ScanPoint<D>]) {
        self.epoch += 1;
        let epoch = self.epoch;
        let this = &*self;
        if sequential(points.len(), self.rays_per_task) && marks_fit(self.spec.len()) {
            with_marks(self.spec.len(), |marks| {
                for pt in points {
                    traverse(&this.spec, origin, pt.p, |i, _, _| {
                        marks[i] = 1;
                        true
                    });
                }
                // Row by row (last axis), so a cell's coordinates come without dividing, and
                // in runs of up to `RUN` cells of a row.
                let n_last = this.spec.shape[D - 1];
                let mut run = [0u32; RUN];
                for (row, marks) in marks.chunks_exact_mut(n_last).enumerate() {
                    let c = this.spec.unlinear(row * n_last);
                    let mut n = 0;
                    drain_marks(marks, |k| {
                        run[n] = k as u32;
                        n += 1;
                        if n == RUN {
                            this.observe_run(row * n_last, c, &run, origin);
                            n = 0;
                        }
                    });
                    this.observe_run(row * n_last, c, &run[..n], origin);
                }
            });
            return;
        }
        points.par_chunks(self.rays_per_task).for_each(|chunk| {
            for pt in chunk {
                traverse(&this.spec, origin, pt.p, |i, c, _| {
                    let s = &this.stamp[i];
                    let old = s.load(Relaxed);
                    if old != epoch && s.compare_exchange(old, epoch, Relaxed, Relaxed).is_ok() {
                        this.observe(i, this.spec.centre(c), origin);
                    }
                    true
                });
            }
        });
    }

    /// `observe` for the cells `ks` (last-axis indices, ascending) of the row that starts at
    /// linear index `base` (its cell: `row`). The geometry of all of
    /// them first, in loops the compiler vectorizes (the square root and the divisions of
    /// eq 5.4 are most of an observation's arithmetic), each lane the same operations as
    /// `observe`'s, then the statistics one cell at a time.
    #[inline]
    fn observe_run(&self, base: usize, row: [usize; D], ks: &[u32], o: [f32; D]) {
        let n = ks.len();
        let mut v = [[0.0f32; RUN]; D];
        let mut r = [0.0f32; RUN];
        let c = self.spec.centre(row);
        for a in 0..D - 1 {
            v[a][..n].fill(o[a] - c[a]);
        }
        let (last, lo, res) = (D - 1, self.spec.origin[D - 1], self.spec.res);
        for (v, &k) in v[last][..n].iter_mut().zip(ks) {
            *v = o[last] - (lo + (k as f32 + 0.5) * res);
        }
        for j in 0..n {
            let mut r2 = 0.0;
            for va in &v {
                r2 += va[j] * va[j];
            }
            r[j] = r2.sqrt();
        }
        let mut u = [[0.0f32; RUN]; D];
        for a in 0..D {
            for j in 0..n {
                u[a][j] = v[a][j] / r[j];
            }
        }
        for (j, &k) in ks.iter().enumerate() {
            self.record(base + k as usize, [v[0][j], v[1][j]], r[j], std::array::from_fn(|a| u[a][j]));
        }
    }

    /// Eq 5.1–5.4 for one (cell, viewpoint) pair; the caller owns cell `i` for this scan.
    #[inline]
    fn observe(&self, i: usize, c: [f32; D], o: [f32; D]) {
        let mut v = [0.0f32; D];
        let mut r2 = 0.0;
        for a in 0..D {
            v[a] = o[a] - c[a];
            r2 += v[a] * v[a];
        }
        let r = r2.sqrt();
        self.record(i, [v[0], v[1]], r, v.map(|va| va / r));
    }

    /// Add to cell `i` one viewpoint at distance `r`, horizontally `vxy` from the centre, in
    /// unit direction `u` (unused, and NaN, when r = 0).
    #[inline(always)]
    fn record(&self, i: usize, vxy: [f32; 2], r: f32, u: [f32; D]) {
        self.n_obs[i].store(self.n_obs[i].load(Relaxed) + 1, Relaxed);
        if r < load_f32(&self.r_min[i]) {
            self.r_min[i].store(r.to_bits(), Relaxed);
        }
        let bit = 1u32 << sector(vxy[0], vxy[1]);
        self.omega[i].store(self.omega[i].load(Relaxed) | bit, Relaxed);
        if r > 0.0 {
            for a in 0..D {
                let s = &self.sum_u[i][a];
                s.store((load_f32(s) + u[a]).to_bits(), Relaxed);
            }
        }
    }

    /// A count that changes whenever cell `i` is updated (its n_obs: every update adds one
    /// observation); 0 if never. Consumers that cache per-cell results recompute a cell when
    /// this changed. (Not a scan stamp: the sequential walk keeps none, one store less per
    /// observed cell.)
    pub fn last_update(&self, i: usize) -> u32 {
        self.n_obs[i].load(Relaxed)
    }

    /// Scans integrated so far.
    pub fn scans(&self) -> u32 {
        self.epoch
    }

    /// The statistics of cell `i` (eq 5.5: σ_θ = 1 − R/k, 0 when k ≤ 1).
    pub fn get(&self, i: usize) -> CellStats {
        let k = self.n_obs[i].load(Relaxed);
        let r = self.sum_u[i].iter().map(|a| load_f32(a).powi(2)).sum::<f32>().sqrt();
        CellStats {
            n_obs: k,
            r_min: load_f32(&self.r_min[i]),
            n_omega: self.omega[i].load(Relaxed).count_ones(),
            sigma_theta: if k <= 1 { 0.0 } else { (1.0 - r / k as f32).max(0.0) },
        }
    }

    /// n_obs of cell `i` (eq 5.1).
    pub fn n_obs(&self, i: usize) -> u32 {
        self.n_obs[i].load(Relaxed)
    }

    /// r_min of cell `i` (eq 5.2; +∞ if never seen).
    pub fn r_min(&self, i: usize) -> f32 {
        load_f32(&self.r_min[i])
    }

    /// The raw Ω bit set of cell `i` (bit s = sector s seen; eq 5.3).
    pub fn omega_bits(&self, i: usize) -> u32 {
        self.omega[i].load(Relaxed)
    }

    /// Σ U of cell `i`: the summed unit vectors towards its viewpoints (eq 5.4).
    pub fn sum_u(&self, i: usize) -> [f32; D] {
        std::array::from_fn(|a| load_f32(&self.sum_u[i][a]))
    }

    /// Observed cells (n_obs > 0) with their cell coordinates, in C order.
    pub fn observed(&self) -> Vec<([usize; D], CellStats)> {
        (0..self.spec.len())
            .filter(|&i| self.n_obs[i].load(Relaxed) > 0)
            .map(|i| (self.spec.unlinear(i), self.get(i)))
            .collect()
    }

    /// Statistics of the cells holding at least one occupied voxel of `gt` (a finer grid over
    /// the same volume), in cell order.
    pub fn occupied_cells(&self, gt: &crate::grid::Grid<u8, D>) -> Vec<CellStats> {
        let mut cells: Vec<usize> = (0..gt.data.len())
            .filter(|&i| gt.data[i] != 0)
            .filter_map(|i| self.spec.index_of(gt.spec.centre(gt.spec.unlinear(i))))
            .collect();
        cells.sort_unstable();
        cells.dedup();
        cells.into_iter().map(|c| self.get(c)).collect()
    }

    /// Σ n_obs over all cells (for summaries).
    pub fn total_observations(&self) -> u64 {
        self.n_obs.par_iter().map(|a| a.load(Relaxed) as u64).sum()
    }
}

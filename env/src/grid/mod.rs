//! Dense grids in 2D and 3D (one type family, generic over the dimension `D`), the exact
//! traversal, the log-odds occupancy map, and the ground projection with its costmap and
//! frontiers (SPEC §3).

pub mod fan;
mod map;
mod projection;
mod traversal;

pub use map::{LOGODDS_SCALE, MapConfig, OccupancyMap, ScanPoint, SensorModel, logit, sigmoid};
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// A copy of atomic words (the map's and the statistics' cells), for `Clone`: read with
/// relaxed loads, so it is a consistent copy only while no scan is being integrated (`&self`
/// of a value no other thread writes).
pub(crate) fn copy_atomics(v: &[AtomicU32]) -> Vec<AtomicU32> {
    v.iter().map(|a| AtomicU32::new(a.load(Relaxed))).collect()
}

/// `copy_atomics` into `dst`, reusing its storage when the lengths agree (`clone_from`: an
/// oracle copies a 43 MB map for every move it tries; a fresh allocation of it costs more in
/// page faults than the copy).
pub(crate) fn copy_atomics_into(dst: &mut Vec<AtomicU32>, src: &[AtomicU32]) {
    if dst.len() != src.len() {
        *dst = copy_atomics(src);
        return;
    }
    for (d, s) in dst.iter_mut().zip(src) {
        *d.get_mut() = s.load(Relaxed);
    }
}
pub use projection::{
    Cell, NEIGHBOURS8, TernaryGrid, cell_at as projection_cell, ground_band, ground_cell, layer_at,
};
pub use traversal::{traverse, traverse_skipping};

/// `x.floor() as i64`, without the library call `floor` is on baseline x86-64 (the walks call
/// it per ray). Exact: truncation, one down for negative non-integers.
#[inline(always)]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub((x < t as f64) as i64)
}

/// Geometry of a dense axis-aligned grid: min corner, cell size, cells per axis.
/// Linear indices are C order (last axis fastest), matching `.npy` files with axes x, y(, z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSpec<const D: usize> {
    /// Min corner, metres.
    pub origin: [f32; D],
    /// Cell side, metres.
    pub res: f32,
    /// Cells per axis.
    pub shape: [usize; D],
}

impl<const D: usize> GridSpec<D> {
    /// A grid from its min corner, cell side and shape; panics if `res` ≤ 0 or an axis has no cell.
    pub fn new(origin: [f32; D], res: f32, shape: [usize; D]) -> Self {
        assert!(res > 0.0 && shape.iter().all(|&n| n > 0), "degenerate grid");
        GridSpec { origin, res, shape }
    }

    /// A grid covering `[lo, hi)` with cells of `res`, `lo` snapped down and `hi` up to
    /// multiples of `align` (so grids of different resolutions share one origin, SPEC §4).
    pub fn covering(lo: [f32; D], hi: [f32; D], res: f32, align: f32) -> Self {
        let mut origin = [0.0; D];
        let mut shape = [0; D];
        for a in 0..D {
            let o = (lo[a] / align).floor() * align;
            let top = (hi[a] / align).ceil() * align;
            origin[a] = o;
            shape[a] = (((top - o) / res).round() as usize).max(1);
        }
        GridSpec { origin, res, shape }
    }

    /// The ground plane of this grid: its first two axes (a 2D grid unchanged).
    pub fn ground(&self) -> GridSpec<2> {
        GridSpec {
            origin: [self.origin[0], self.origin[1]],
            res: self.res,
            shape: [self.shape[0], self.shape[1]],
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the grid holds no cell (never true of a grid built by `new`).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Strides of the C-order layout.
    pub fn strides(&self) -> [usize; D] {
        let mut s = [1; D];
        for a in (0..D.saturating_sub(1)).rev() {
            s[a] = s[a + 1] * self.shape[a + 1];
        }
        s
    }

    /// Cell coordinates of a point (may be outside the grid). In f64: in f32 a point within
    /// ~2 µm of a boundary 30 m from the origin rounds into the neighbouring cell.
    #[inline]
    pub fn cell_of(&self, p: [f32; D]) -> [i64; D] {
        let mut c = [0; D];
        for a in 0..D {
            c[a] = floor_i64((p[a] as f64 - self.origin[a] as f64) / self.res as f64);
        }
        c
    }

    /// Whether cell coordinates `c` (possibly negative or beyond the shape) lie inside the grid.
    #[inline]
    pub fn contains_cell(&self, c: [i64; D]) -> bool {
        (0..D).all(|a| c[a] >= 0 && (c[a] as usize) < self.shape[a])
    }

    /// Linear index of an in-grid cell.
    #[inline]
    pub fn linear(&self, c: [usize; D]) -> usize {
        let mut i = 0;
        for a in 0..D {
            i = i * self.shape[a] + c[a];
        }
        i
    }

    /// Linear index of the cell holding `p`, if inside.
    #[inline]
    pub fn index_of(&self, p: [f32; D]) -> Option<usize> {
        let c = self.cell_of(p);
        self.contains_cell(c).then(|| self.linear(c.map(|v| v as usize)))
    }

    /// Cell coordinates of a linear index.
    pub fn unlinear(&self, mut i: usize) -> [usize; D] {
        let mut c = [0; D];
        for a in (0..D).rev() {
            c[a] = i % self.shape[a];
            i /= self.shape[a];
        }
        c
    }

    /// Centre of a cell in world coordinates.
    #[inline]
    pub fn centre(&self, c: [usize; D]) -> [f32; D] {
        let mut p = [0.0; D];
        for a in 0..D {
            p[a] = self.origin[a] + (c[a] as f32 + 0.5) * self.res;
        }
        p
    }

    /// Max corner of the grid.
    pub fn max_corner(&self) -> [f32; D] {
        let mut p = self.origin;
        for a in 0..D {
            p[a] += self.shape[a] as f32 * self.res;
        }
        p
    }
}

/// A dense grid of values over a [`GridSpec`].
#[derive(Clone, Debug)]
pub struct Grid<T, const D: usize> {
    /// Geometry of the grid.
    pub spec: GridSpec<D>,
    /// Cell values in C order (index `spec.linear(c)`).
    pub data: Vec<T>,
}

impl<T: Clone, const D: usize> Grid<T, D> {
    /// A grid with every cell set to `value`.
    pub fn filled(spec: GridSpec<D>, value: T) -> Self {
        Grid { data: vec![value; spec.len()], spec }
    }
}

impl<T, const D: usize> Grid<T, D> {
    /// A grid whose cell of linear index `i` holds `f(i)`.
    pub fn from_fn(spec: GridSpec<D>, f: impl FnMut(usize) -> T) -> Self {
        Grid { data: (0..spec.len()).map(f).collect(), spec }
    }

    /// The value of in-grid cell `c`.
    #[inline]
    pub fn get(&self, c: [usize; D]) -> &T {
        &self.data[self.spec.linear(c)]
    }

    /// The value of in-grid cell `c`, mutable.
    #[inline]
    pub fn get_mut(&mut self, c: [usize; D]) -> &mut T {
        let i = self.spec.linear(c);
        &mut self.data[i]
    }
}

/// An f32 as the f64 with the same shortest decimal form (0.1f32 → 0.1, not 0.100000001):
/// voxel sizes are typed as decimals, and metric distances should be in those units.
pub fn decimal_f64(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(v as f64)
}

/// A 2D cell index as (i, j).
pub type Cell2 = [usize; 2];

/// Drop the last axis of a 3D spec (the ground plane of a 3D grid).
pub fn ground_spec(spec: &GridSpec<3>) -> GridSpec<2> {
    GridSpec::new([spec.origin[0], spec.origin[1]], spec.res, [spec.shape[0], spec.shape[1]])
}

thread_local! {
    /// See [`with_marks`]. All zero between calls.
    static MARKS: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Run `f` with this thread's scratch set of `n` indices (one byte each, all 0 on entry); `f`
/// must leave it all 0 again (drain it: [`drain_marks`], or the map's own drain).
///
/// Why: a sequential scan (a 2D lidar, 360 rays) walks ~90,000 cells, many of them shared by
/// neighbouring rays near the robot, and far out on map cache lines that are cold (each of the
/// 32 envs a thread steps has its own map). Marking the crossed cells here (a store per visit,
/// no load) and then updating each marked cell once, in storage order, replaces scattered
/// read-modify-writes by one forward pass, which the map's drain also vectorizes and uses to
/// skip free space that no miss can change (`bench env` quality-2d: 1.15× for the split, 1.39×
/// with the skip; medians of alternated runs). Per thread, not per map, so it stays in cache
/// from one env to the next.
pub(crate) fn with_marks<R>(n: usize, f: impl FnOnce(&mut [u8]) -> R) -> R {
    MARKS.with_borrow_mut(|marks| {
        if marks.len() < n {
            marks.resize(n, 0);
        }
        let marks = &mut marks[..n];
        let r = f(marks);
        debug_assert!(marks.iter().all(|&m| m == 0), "marks left set");
        r
    })
}

/// Whether a scratch set of `n` indices is small enough to keep per thread (a 2D map, a
/// quality-3d map of 60 × 60 × 3 m at 0.1 m, any statistics grid).
pub(crate) fn marks_fit(n: usize) -> bool {
    n <= 1 << 25
}

/// Whether a scan of `rays` rays is walked in one task (marks, then one drain) rather than
/// in parallel chunks of `rays_per_task`: a small scan (a 2D lidar), or any scan on a thread
/// already running one of many parallel jobs (a rayon worker: the envs of a VecEnv, each
/// stepped as one job). Either walk gives the same map.
pub(crate) fn sequential(rays: usize, rays_per_task: usize) -> bool {
    rays <= rays_per_task || rayon::current_thread_index().is_some()
}

/// Call `f(i)` for every set index of `marks`, in increasing order, and clear it.
#[inline]
pub(crate) fn drain_marks(marks: &mut [u8], mut f: impl FnMut(usize)) {
    let marks_len = marks.len();
    let mut words = marks.chunks_exact_mut(8);
    for (w, chunk) in (&mut words).enumerate() {
        // Little-endian on every target: byte k is bits 8k..8k + 8.
        let mut v = u64::from_le_bytes(chunk.try_into().expect("8 bytes"));
        if v == 0 {
            continue;
        }
        chunk.fill(0);
        while v != 0 {
            let k = v.trailing_zeros() / 8;
            f(w * 8 + k as usize);
            v &= !(0xff << (8 * k));
        }
    }
    let rest = words.into_remainder();
    let base = marks_len - rest.len();
    for (k, m) in rest.iter_mut().enumerate() {
        if *m != 0 {
            *m = 0;
            f(base + k);
        }
    }
}

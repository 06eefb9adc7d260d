//! Map quality (SPEC §4–§5): the metrics, Q and the degradation models are the crate
//! `sylva-quality` (no simulator in it), re-exported here; this module adds what reads the
//! simulator's grids and maps: `evaluate` on aligned grids, the per-cuboid fields of the
//! viewer, the growing-map tracker and the metrics' timing bench.

pub mod field;
pub mod timing;
pub mod tracker;

pub use sylva_quality::*;
pub use timing::{MetricsBench, bench_metrics};
pub use tracker::QTracker;

use crate::grid::{Grid, decimal_f64};

/// Evaluate every cuboid of aligned reconstruction and ground-truth grids (same spec; each
/// dimension a multiple of `n`), cuboids in C order, in parallel: `sylva_quality::evaluate` on
/// the grids' voxels. `keep(index)` selects the cuboids (e.g. a region of interest).
pub fn evaluate<const D: usize>(
    rec: &Grid<f32, D>,
    gt: &Grid<f32, D>,
    n: usize,
    cfg: &QualityConfig,
    keep: impl Fn(&[usize; D]) -> bool + Sync,
) -> Vec<CuboidQuality> {
    assert_eq!(rec.spec.shape, gt.spec.shape, "grids must be aligned");
    sylva_quality::evaluate(&rec.data, &gt.data, rec.spec.shape, decimal_f64(rec.spec.res), n, cfg, keep)
}

/// Copy cuboid `idx` (n per side) out of a grid, C order.
pub fn extract<const D: usize>(g: &Grid<f32, D>, idx: [usize; D], n: usize) -> Vec<f32> {
    sylva_quality::extract_rows(idx, n, |c, out| {
        let i = g.spec.linear(c);
        out.extend_from_slice(&g.data[i..i + n])
    })
}

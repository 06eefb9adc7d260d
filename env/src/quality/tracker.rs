//! Q of a map while it is being built (SPEC §5, eq 6.5): the Q metrics of every cuboid of a
//! region are cached, and after each scan only the cuboids the scan touched are recomputed.
//! The statistics grid is the cuboid grid and is walked along the same rays as the map, so its
//! per-cell update count (`ViewpointStats::last_update`) says which cuboids may have changed.

use super::{CuboidQuality, CuboidShape, QualityConfig, Summary, q_metrics, summarize};
use crate::grid::{Grid, OccupancyMap};
use crate::stats::ViewpointStats;
use rayon::prelude::*;

/// The Q metrics of a region's cuboids, cached and recomputed only for the cuboids whose
/// statistics changed since the last update (SPEC §5, eq 6.5).
#[derive(Clone)]
pub struct QTracker<const D: usize> {
    n: usize,
    res: f64,
    cfg: QualityConfig,
    /// Per region cuboid: the statistics stamp its cached metrics were computed at.
    stamps: Vec<Option<u32>>,
    cubs: Vec<CuboidQuality>,
}

impl<const D: usize> QTracker<D> {
    /// Track the cuboids of `n` voxels per side (of `res` metres) among `counts` cuboids that
    /// `keep` selects (the region of interest).
    pub fn new(
        counts: [usize; D],
        n: usize,
        res: f64,
        cfg: QualityConfig,
        keep: impl Fn(&[usize; D]) -> bool,
    ) -> Self {
        let spec = crate::grid::GridSpec::new([0.0; D], 1.0, counts);
        let cubs: Vec<CuboidQuality> = (0..spec.len())
            .map(|i| spec.unlinear(i))
            .filter(|c| keep(c))
            .map(|c| CuboidQuality {
                index: c.to_vec(),
                set: super::Set::Empty,
                observed: false,
                metrics: Default::default(),
            })
            .collect();
        QTracker { n, res, cfg, stamps: vec![None; cubs.len()], cubs }
    }

    /// Bring every changed cuboid up to date and return Q, Q_AHD, Q_all over the region.
    pub fn update(&mut self, map: &OccupancyMap<D>, stats: &ViewpointStats<D>, gt: &Grid<f32, D>) -> Summary {
        let n = self.n;
        assert_eq!(stats.spec.shape.map(|s| s * n), map.spec.shape, "statistics grid = cuboid grid");
        let shape = [n; D];
        let c = CuboidShape { shape: &shape, res: self.res };
        let cfg = &self.cfg;
        self.cubs.par_iter_mut().zip(self.stamps.par_iter_mut()).for_each(|(q, seen)| {
            let idx: [usize; D] = std::array::from_fn(|a| q.index[a]);
            let now = stats.last_update(stats.spec.linear(idx));
            if *seen == Some(now) {
                return;
            }
            *seen = Some(now);
            let rec = map_cuboid(map, idx, n);
            let (set, observed, metrics) = q_metrics(&rec, &super::extract(gt, idx, n), c, cfg);
            (q.set, q.observed, q.metrics) = (set, observed, metrics);
        });
        summarize(&self.cubs, c.len(), c.worst_ahd())
    }

    /// `quality::q_minmax` (the thesis's min–max normalized Q) of the cuboids as last updated.
    pub fn q_minmax(&self) -> f64 {
        super::q_minmax(&self.cubs)
    }
}

/// The occupancy probabilities of cuboid `idx` (n voxels per side) of a map, C order.
pub fn map_cuboid<const D: usize>(map: &OccupancyMap<D>, idx: [usize; D], n: usize) -> Vec<f32> {
    sylva_quality::extract_rows(idx, n, |first, out| map.probs_row(first, n, out))
}

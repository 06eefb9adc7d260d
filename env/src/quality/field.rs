//! The quality of every cuboid of a map, measured against the ground truth (eq 6.5's terms) and
//! predicted from the viewpoint statistics (SPEC §8): what the quality overlays of the top views
//! and the 3D viewer colour.

use super::{QualityConfig, evaluate};
use crate::grid::{Grid, GridSpec, OccupancyMap};
use crate::predictor::Predictor;
use crate::stats::ViewpointStats;

/// One value per cuboid of a statistics grid (C order over `spec`); None where the cuboid has
/// no value (not observed).
#[derive(Clone, Debug, PartialEq)]
pub struct CuboidField<const D: usize> {
    /// The cuboid grid (the statistics grid's spec).
    pub spec: GridSpec<D>,
    /// The value of each cuboid, in [0, 1].
    pub values: Vec<Option<f32>>,
}

impl<const D: usize> CuboidField<D> {
    /// Each cuboid's term of Q (eq 6.5, SPEC §5): COV in U_occ, 1 − L1/N in U_empty, the set
    /// decided by the ground truth `gt` (0/1 on `map`'s grid, as `ExploreEnv::q_tracker` gives
    /// it); None where the map has not observed the cuboid. `n` is the cuboid side in voxels.
    pub fn measured(
        map: &OccupancyMap<D>,
        gt: &Grid<f32, D>,
        n: usize,
        cfg: &QualityConfig,
    ) -> CuboidField<D> {
        let rec = Grid { spec: map.spec, data: map.probabilities_iter().collect::<Vec<f32>>() };
        let counts = map.spec.shape.map(|s| s / n);
        let spec = GridSpec::new(map.spec.origin, map.spec.res * n as f32, counts);
        let voxels = n.pow(D as u32) as f64;
        let values = evaluate(&rec, gt, n, cfg, |_| true)
            .iter()
            .map(|c| c.observed.then(|| super::q_term(c.set, &c.metrics, voxels) as f32))
            .collect();
        CuboidField { spec, values }
    }

    /// Each cuboid's predicted quality (the heatmap's value, SPEC §8): U_occ where the map has a
    /// voxel with p > `threshold` in the cuboid; None where no ray crossed it.
    pub fn predicted(
        stats: &ViewpointStats<D>,
        map: &OccupancyMap<D>,
        pred: &Predictor,
        threshold: f32,
        max_range: f32,
    ) -> CuboidField<D> {
        let n = (stats.spec.res / map.spec.res).round() as usize;
        let t = OccupancyMap::<D>::quantize(threshold);
        let scorer = pred.scorer(max_range);
        let values = (0..stats.spec.len())
            .map(|si| {
                let s = stats.get(si);
                (s.n_obs > 0).then(|| {
                    let cub = stats.spec.unlinear(si);
                    let occupied = map.any_exceeds_in(cub.map(|v| v * n), cub.map(|v| (v + 1) * n), t);
                    scorer.quality(&s, occupied)
                })
            })
            .collect();
        CuboidField { spec: stats.spec, values }
    }

    /// The field seen from above: per ground column (C order over `spec.ground()`), the mean of
    /// the column's values (in 2D the field itself); None where the column has none.
    pub fn columns(&self) -> Vec<Option<f32>> {
        let layers = if D == 3 { self.spec.shape[2] } else { 1 };
        self.values
            .chunks(layers)
            .map(|col| {
                let (sum, k) = col.iter().flatten().fold((0.0f32, 0usize), |(s, k), &v| (s + v, k + 1));
                (k > 0).then(|| sum / k as f32)
            })
            .collect()
    }

    /// The values as bytes, 0–254 for [0, 1] and 255 for none (the viewer's encoding).
    pub fn to_bytes(&self) -> Vec<u8> {
        self.values.iter().map(|v| v.map_or(255, |q| (q.clamp(0.0, 1.0) * 254.0).round() as u8)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_average_the_values_of_each_column() {
        let spec = GridSpec::new([0.0; 3], 1.0, [1, 2, 3]);
        let f = CuboidField { spec, values: vec![Some(0.2), None, Some(0.6), None, None, None] };
        assert_eq!(f.columns(), vec![Some(0.4), None]);
        assert_eq!(f.to_bytes(), vec![51, 255, 152, 255, 255, 255]);
    }
}

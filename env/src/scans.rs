//! Saved scans (`simulate --scans`): reading them back and integrating them into a fresh map,
//! for `sylva map` and for comparing mappers (OctoMap) on identical input.

use crate::error::{Error, Result};
use crate::grid::{GridSpec, MapConfig, OccupancyMap, ScanPoint};
use crate::io::read_points_npy;
use std::path::Path;

/// Scans of a `scans/` folder: origins and points, in the map frame.
pub struct SavedScans {
    /// Sensor origin of each scan, map frame, metres (`origins.npy`).
    pub origins: Vec<[f32; 3]>,
    /// Points of each scan, map frame, metres (`scan_NNNNN.npy`), in the order of `origins`.
    pub scans: Vec<Vec<[f32; 3]>>,
}

impl SavedScans {
    /// Read a `scans/` folder written by `simulate --scans`; errors if `dir` is not a folder or a
    /// file is missing or unreadable.
    pub fn read(dir: &Path) -> Result<SavedScans> {
        if !dir.is_dir() {
            return Err(Error::input(format!(
                "--scans {}: not a folder (expected simulate's scans/ folder)",
                dir.display()
            )));
        }
        let origins = read_points_npy(&dir.join("origins.npy"))?;
        let scans = (0..origins.len())
            .map(|k| read_points_npy(&dir.join(format!("scan_{k:05}.npy"))))
            .collect::<Result<Vec<_>>>()?;
        Ok(SavedScans { origins, scans })
    }

    /// A grid holding every origin and point, origin snapped to a multiple of `res`.
    pub fn bounds(&self, res: f32) -> GridSpec<3> {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in self.origins.iter().chain(self.scans.iter().flatten()) {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if !lo[0].is_finite() {
            return GridSpec::new([0.0; 3], res, [1; 3]);
        }
        // hi + res: a point exactly on a multiple of res still gets its own voxel.
        GridSpec::covering(lo, hi.map(|v| v + res), res, res)
    }

    /// Integrate every scan in order into `map` (ground returns: points below
    /// `ground_filter_z`).
    pub fn integrate(&self, map: &mut OccupancyMap<3>, cfg: &MapConfig) {
        let mut pts = Vec::new();
        for (o, scan) in self.origins.iter().zip(&self.scans) {
            pts.clear();
            pts.extend(scan.iter().map(|&p| ScanPoint { p, ground: p[2] < cfg.ground_filter_z }));
            map.integrate(*o, &pts);
        }
    }
}

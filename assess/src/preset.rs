//! `--preset`: a named set of assessment settings (configs/assess/*.toml), so that a study's
//! settings are a file; a flag given on the command line overrides the preset's value.

use serde::{Deserialize, Serialize};
use sylva_core::error::{Result, check_range};

/// The settings a preset may fix; each is also a flag of `sylva assess`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AssessPreset {
    /// `--max-range`, metres.
    pub max_range: Option<f32>,
    /// `--z-range`, metres: [lo, hi].
    pub z_range: Option<[f32; 2]>,
    /// `--skip-turning`, degrees per second.
    pub skip_turning: Option<f64>,
    /// `--res`, metres.
    pub res: Option<f32>,
    /// `--cuboid`, voxels per side.
    pub cuboid: Option<usize>,
    /// `--max-pose-gap`, seconds.
    pub max_pose_gap: Option<f64>,
}

impl sylva_core::Validate for AssessPreset {
    fn validate(&self, f: &str) -> Result<()> {
        if let Some(v) = self.max_range {
            check_range(f, "max_range", v, 0.01, 1000.0)?;
        }
        if let Some([lo, hi]) = self.z_range {
            check_range(f, "z_range[0]", lo, -1e4, 1e4)?;
            check_range(f, "z_range[1]", hi, lo + 1e-3, 1e4)?;
        }
        if let Some(v) = self.skip_turning {
            check_range(f, "skip_turning", v, 0.0, 10_000.0)?;
        }
        if let Some(v) = self.max_pose_gap {
            check_range(f, "max_pose_gap", v, 0.0, 3600.0)?;
        }
        Ok(())
    }
}

//! One lidar scan read from a file (SPEC §12.3): PCD, PLY, LAS/LAZ or NPY, in the sensor
//! frame. Every reader checks a declared size against the file before it reserves memory for
//! it and answers a bad file with one line naming it.
//!
//! A ray without a return is a point at the origin (Ouster's driver) or a NaN point (PCL's
//! organized clouds). In an organized cloud (rows × columns of the lidar's beams) such entries
//! are kept by index, since the beam's row and column give the ray's direction; in an
//! unorganized cloud they carry no direction and are dropped and counted.

mod las;
mod npy;
mod pcd;
mod ply;
mod write;

pub use write::write_scan;

use std::path::Path;
use sylva_core::error::{Error, Result};

/// A scan file's format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanFormat {
    /// Point Cloud Library's PCD (ascii, binary, binary_compressed).
    Pcd,
    /// Stanford PLY (ascii, binary little and big endian); the `vertex` element.
    Ply,
    /// ASPRS LAS 1.0–1.4, and LAZ.
    Las,
    /// NumPy `.npy`: (N, 3) or (N, 4) points, or (H, W, 3) / (H, W, 4) organized, float32 or
    /// float64; a fourth column (intensity) is ignored.
    Npy,
}

impl ScanFormat {
    /// The format of a file from its extension (`.pcd`, `.ply`, `.las`, `.laz`, `.npy`, any case).
    pub fn of(path: &Path) -> Option<ScanFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "pcd" => Some(ScanFormat::Pcd),
            "ply" => Some(ScanFormat::Ply),
            "las" | "laz" => Some(ScanFormat::Las),
            "npy" => Some(ScanFormat::Npy),
            _ => None,
        }
    }

    /// `pcd`, `ply`, `las` or `npy` (the `--scan-format` names).
    pub fn from_name(name: &str) -> Result<ScanFormat> {
        match name {
            "pcd" => Ok(ScanFormat::Pcd),
            "ply" => Ok(ScanFormat::Ply),
            "las" | "laz" => Ok(ScanFormat::Las),
            "npy" => Ok(ScanFormat::Npy),
            _ => Err(Error::input(format!("--scan-format `{name}`: expected pcd, ply, las or npy"))),
        }
    }

    /// The file extension of the format.
    pub fn extension(self) -> &'static str {
        match self {
            ScanFormat::Pcd => "pcd",
            ScanFormat::Ply => "ply",
            ScanFormat::Las => "las",
            ScanFormat::Npy => "npy",
        }
    }
}

/// The beam layout of an organized cloud.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Organized {
    /// Columns (azimuth steps).
    pub width: usize,
    /// Rows (beams).
    pub height: usize,
    /// Row-major indices (row · width + column) of the entries without a return.
    pub no_return: Vec<u32>,
}

/// One scan: its returns in the sensor frame and what was dropped.
#[derive(Clone, Debug, PartialEq)]
pub struct Cloud {
    /// The returns, metres, in file order.
    pub points: Vec<[f32; 3]>,
    /// Set for an organized cloud (PCD or NPY with more than one row).
    pub organized: Option<Organized>,
    /// Entries of an unorganized cloud that are not finite, dropped.
    pub non_finite: usize,
    /// Entries of an unorganized cloud at the origin (no return), dropped.
    pub at_origin: usize,
    /// The scan's time where the file carries one (LAS: the earliest GPS time of its points),
    /// seconds.
    pub stamp: Option<f64>,
}

/// Collects a file's entries into a [`Cloud`].
pub(crate) struct Builder {
    cloud: Cloud,
    index: u32,
}

impl Builder {
    /// `organized` = (width, height) for an organized cloud.
    pub(crate) fn new(organized: Option<(usize, usize)>) -> Builder {
        let organized = organized.map(|(width, height)| Organized { width, height, no_return: Vec::new() });
        Builder {
            cloud: Cloud { points: Vec::new(), organized, non_finite: 0, at_origin: 0, stamp: None },
            index: 0,
        }
    }

    pub(crate) fn push(&mut self, p: [f64; 3]) {
        let finite = p.iter().all(|v| v.is_finite());
        let origin = p == [0.0; 3];
        match &mut self.cloud.organized {
            Some(o) if !finite || origin => o.no_return.push(self.index),
            None if !finite => self.cloud.non_finite += 1,
            None if origin => self.cloud.at_origin += 1,
            _ => self.cloud.points.push(p.map(|v| v as f32)),
        }
        self.index = self.index.wrapping_add(1);
    }

    pub(crate) fn stamp(&mut self, t: f64) {
        if t.is_finite() {
            self.cloud.stamp = Some(self.cloud.stamp.map_or(t, |s: f64| s.min(t)));
        }
    }

    pub(crate) fn finish(self) -> Cloud {
        self.cloud
    }
}

impl Cloud {
    /// Read one scan; the format from `format`, else from the file's extension.
    pub fn read(path: &Path, format: Option<ScanFormat>) -> Result<Cloud> {
        let format = match format.or_else(|| ScanFormat::of(path)) {
            Some(f) => f,
            None => {
                return Err(Error::input(format!(
                    "{}: unknown scan format (expected a .pcd, .ply, .las, .laz or .npy file, or --scan-format)",
                    path.display()
                )));
            }
        };
        match format {
            ScanFormat::Npy => npy::read(path),
            ScanFormat::Ply => {
                let bytes = std::fs::read(path).map_err(|e| Error::user_io(path, e))?;
                ply::parse(&bytes, &path.display().to_string())
            }
            ScanFormat::Pcd => {
                let bytes = std::fs::read(path).map_err(|e| Error::user_io(path, e))?;
                pcd::parse(&bytes, &path.display().to_string())
            }
            ScanFormat::Las => las::read(path),
        }
    }

    /// Entries read (returns, no-return entries and dropped ones).
    pub fn entries(&self) -> usize {
        self.points.len()
            + self.non_finite
            + self.at_origin
            + self.organized.as_ref().map_or(0, |o| o.no_return.len())
    }
}

//! Writing one scan in the sensor frame (`simulate --scans --scan-format`): PCD and NPY
//! organized (rows × columns of beams, a ray without return at the origin, as Ouster's driver
//! writes it), PLY and LAS with the returns only (an unorganized format cannot say which beam
//! an entry was).

use super::ScanFormat;
use pcd_rs::{DataKind, DynRecord, DynWriter, Field, Schema, ValueKind, WriterInit};
use std::path::Path;
use sylva_core::error::{Error, Result};

/// LAS coordinates are integers times this scale: 10⁻⁶ m keeps a point within half a
/// micrometre, below the f32 spacing of a 20 m range (2 µm).
const LAS_SCALE: f64 = 1e-6;

/// Write `entries` (row-major `width × height` beams; `None` marks a ray without return) to
/// `path`; `stamp` (seconds) goes into LAS's GPS time.
pub fn write_scan(
    path: &Path,
    format: ScanFormat,
    entries: &[Option<[f32; 3]>],
    width: usize,
    stamp: f64,
) -> Result<()> {
    let io = |e: String| Error::input(format!("writing {}: {e}", path.display()));
    let height = entries.len().checked_div(width).unwrap_or(0);
    let organized: Vec<[f32; 3]> = entries.iter().map(|e| e.unwrap_or([0.0; 3])).collect();
    let returns = || entries.iter().flatten();
    match format {
        ScanFormat::Npy => {
            let flat: Vec<f32> = organized.iter().flatten().copied().collect();
            sylva_env::io::write_npy(path, &[height, width, 3], &flat)
        }
        ScanFormat::Pcd => {
            let schema = Schema::from_iter([
                ("x", ValueKind::F32, 1),
                ("y", ValueKind::F32, 1),
                ("z", ValueKind::F32, 1),
            ]);
            let init = WriterInit {
                width: width as u64,
                height: height as u64,
                viewpoint: Default::default(),
                data_kind: DataKind::Binary,
                schema: Some(schema),
                version: None,
            };
            let mut w: DynWriter<_> = init.create(path).map_err(|e| io(e.to_string()))?;
            for p in &organized {
                w.push(&DynRecord(p.iter().map(|&v| Field::F32(vec![v])).collect()))
                    .map_err(|e| io(e.to_string()))?;
            }
            w.finish().map_err(|e| io(e.to_string()))
        }
        ScanFormat::Ply => sylva_env::io::write_ply(
            path,
            &returns().copied().collect::<Vec<_>>(),
            "sylva scan, sensor frame",
        ),
        ScanFormat::Las => {
            let mut b = las::Builder::from((1, 4));
            b.point_format = las::point::Format::new(1).map_err(|e| io(e.to_string()))?;
            let t = las::Transform { scale: LAS_SCALE, offset: 0.0 };
            b.transforms = las::Vector { x: t, y: t, z: t };
            let header = b.into_header().map_err(|e| io(e.to_string()))?;
            let mut w = las::Writer::from_path(path, header).map_err(|e| io(e.to_string()))?;
            for p in returns() {
                let [x, y, z] = p.map(f64::from);
                w.write_point(las::Point { x, y, z, gps_time: Some(stamp), ..Default::default() })
                    .map_err(|e| io(e.to_string()))?;
            }
            w.close().map_err(|e| io(e.to_string()))
        }
    }
}

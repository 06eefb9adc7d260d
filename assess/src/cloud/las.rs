//! LAS / LAZ scans through the `las` crate (with `laz`), read in batches; the scan's time is
//! its earliest point's GPS time.

use super::{Builder, Cloud};
use las::Reader;
use std::path::Path;
use sylva_core::error::{Error, Result};

/// Points decoded at a time.
const BATCH: u64 = 1 << 16;

pub(super) fn read(path: &Path) -> Result<Cloud> {
    let bad = |m: String| Error::input(format!("{}: {m}", path.display()));
    let size = std::fs::metadata(path).map_err(|e| Error::user_io(path, e))?.len();
    let mut reader =
        Reader::from_path(path).map_err(|e| bad(format!("not a readable LAS/LAZ file ({e})")))?;
    let header = reader.header();
    let version = header.version();
    if version.major != 1 || version.minor > 4 {
        return Err(bad(format!("LAS version {version} (supported: 1.0 to 1.4)")));
    }
    let declared = header.number_of_points();
    let record = header.point_format().len() as u64;
    if !header.point_format().is_compressed && declared.checked_mul(record).is_none_or(|b| b > size) {
        return Err(bad(format!(
            "{declared} points of {record} bytes declared, more than the file's {size} bytes (truncated or a damaged header)"
        )));
    }
    let mut b = Builder::new(None);
    let mut read = 0u64;
    while read < declared {
        let pd = reader
            .read_points(BATCH.min(declared - read))
            .map_err(|e| bad(format!("unreadable points ({e})")))?;
        if pd.is_empty() {
            break;
        }
        for p in pd.points() {
            let p = p.map_err(|e| bad(format!("unreadable point ({e})")))?;
            b.push([p.x, p.y, p.z]);
            if let Some(t) = p.gps_time {
                b.stamp(t);
            }
            read += 1;
        }
    }
    if read != declared {
        return Err(bad(format!("{declared} points declared, {read} read (truncated)")));
    }
    Ok(b.finish())
}

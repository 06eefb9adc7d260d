//! PCD scans through pcd-rs (ascii, binary, binary_compressed; PCD 0.7), after checking what
//! the header declares against the file: pcd-rs reserves the declared compressed and
//! uncompressed sizes before reading them.

use super::{Builder, Cloud};
use pcd_rs::{DataKind, DynReader, Field, PcdMeta};
use std::io::{Cursor, Read};
use sylva_core::error::{Error, Result};

/// LZF's largest expansion: a back reference of at most 264 bytes costs 3 (2 + a length byte).
const LZF_MAX_RATIO: usize = 90;

pub(super) fn parse(bytes: &[u8], source: &str) -> Result<Cloud> {
    let bad = |m: String| Error::input(format!("{source}: {m}"));
    let mut cur = Cursor::new(bytes);
    let meta = PcdMeta::from_reader(&mut cur).map_err(|e| bad(format!("not a readable PCD header ({e})")))?;
    let data = bytes.len() - cur.position() as usize;
    let record: usize = meta.field_defs.iter().map(|f| f.kind.byte_size() * f.count as usize).sum();
    let points = usize::try_from(meta.num_points).unwrap_or(usize::MAX);
    let declared = points.checked_mul(record);
    if meta.width.checked_mul(meta.height) != Some(meta.num_points) {
        return Err(bad(format!(
            "WIDTH {} × HEIGHT {} is not POINTS {}",
            meta.width, meta.height, meta.num_points
        )));
    }
    match meta.data {
        DataKind::Binary => {
            if declared.is_none_or(|b| b > data) {
                return Err(bad(format!(
                    "{} points of {record} bytes declared, more than the file's {data} bytes of data (truncated or a damaged header)",
                    meta.num_points
                )));
            }
        }
        DataKind::BinaryCompressed => {
            let mut sizes = [0u8; 8];
            cur.read_exact(&mut sizes).map_err(|_| bad("truncated before the compressed sizes".into()))?;
            let compressed = u32::from_le_bytes(sizes[..4].try_into().unwrap()) as usize;
            let uncompressed = u32::from_le_bytes(sizes[4..].try_into().unwrap()) as usize;
            if compressed > data - 8 {
                return Err(bad(format!(
                    "{compressed} compressed bytes declared, more than the file's {} (truncated)",
                    data - 8
                )));
            }
            if declared != Some(uncompressed) {
                return Err(bad(format!(
                    "{uncompressed} uncompressed bytes declared for {} points of {record} bytes",
                    meta.num_points
                )));
            }
            if uncompressed > LZF_MAX_RATIO * compressed + 64 {
                return Err(bad(format!(
                    "{uncompressed} uncompressed bytes from {compressed} compressed: more than LZF can expand to"
                )));
            }
        }
        DataKind::Ascii => {}
    }
    let find = |axis: &str| -> Result<usize> {
        match meta.field_defs.iter().position(|f| f.name == axis) {
            Some(i) if meta.field_defs.fields[i].count == 1 => Ok(i),
            Some(_) => Err(bad(format!("field `{axis}` has COUNT > 1"))),
            None => Err(bad(format!(
                "no `{axis}` field (FIELDS {})",
                meta.field_defs.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(" ")
            ))),
        }
    };
    let xyz = [find("x")?, find("y")?, find("z")?];
    let organized = (meta.height > 1).then_some((meta.width as usize, meta.height as usize));
    let reader = DynReader::from_bytes(bytes).map_err(|e| bad(format!("unreadable ({e})")))?;
    let mut b = Builder::new(organized);
    for rec in reader {
        let rec = rec.map_err(|e| bad(format!("unreadable data ({e})")))?;
        let v = xyz.map(|i| match rec.0.get(i) {
            Some(Field::F32(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::F64(v)) => v.first().copied().unwrap_or(f64::NAN),
            Some(Field::I8(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::U8(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::I16(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::U16(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::I32(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::U32(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::I64(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            Some(Field::U64(v)) => v.first().map_or(f64::NAN, |&x| x as f64),
            None => f64::NAN,
        });
        b.push(v);
    }
    let cloud = b.finish();
    if cloud.entries() as u64 != meta.num_points {
        return Err(bad(format!(
            "{} points declared, {} read (truncated)",
            meta.num_points,
            cloud.entries()
        )));
    }
    Ok(cloud)
}

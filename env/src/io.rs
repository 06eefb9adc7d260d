//! Data files: `.npy` arrays (npyz), PLY point clouds, PNG images and JSON, each written
//! atomically through sylva-core's `out` (re-exported here with its staging folder).

use crate::error::{Error, Result};
use std::fs;
use std::io::Write;
use std::path::Path;
pub use sylva_core::out::{OutDir, write_atomic};

/// Write a C-order `.npy` array of any npyz-serializable element type.
pub fn write_npy<T: npyz::AutoSerialize + Copy>(path: &Path, shape: &[usize], data: &[T]) -> Result<()> {
    assert_eq!(shape.iter().product::<usize>(), data.len());
    write_npy_iter(path, shape, data.iter().copied())
}

/// Write a C-order `.npy` array from an iterator of exactly `shape.iter().product()` values,
/// without holding the array in memory.
pub fn write_npy_iter<T: npyz::AutoSerialize>(
    path: &Path,
    shape: &[usize],
    data: impl Iterator<Item = T>,
) -> Result<()> {
    let shape: Vec<u64> = shape.iter().map(|&v| v as u64).collect();
    write_atomic(path, |w| {
        use npyz::WriterBuilder;
        let mut out = npyz::WriteOptions::new().default_dtype().shape(&shape).writer(w).begin_nd()?;
        out.extend(data)?;
        out.finish()
    })
}

/// What an array's values mean when read as probabilities or ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArrayRole {
    /// Ground truth: uint8 / bool / float, non-zero (> 0.5 for floats) = occupied.
    GroundTruth,
    /// Probabilities: float32 / float64 in [0, 1], or uint8 read as v / 255.
    Probability,
}

/// The `.npy` file in `bytes`, its header's declared size checked against the file first
/// (npyz reserves whatever the header declares, up to 4 GB).
fn npy_file<'a>(bytes: &'a [u8], shown: &std::path::Display) -> Result<npyz::NpyFile<&'a [u8]>> {
    let not = |why: &str| Error::input(format!("{shown}: not a .npy file ({why})"));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(not("no \\x93NUMPY magic"));
    }
    let (prefix, declared) = match bytes[6] {
        1 => (10, u16::from_le_bytes([bytes[8], bytes[9]]) as usize),
        2 | 3 if bytes.len() >= 12 => {
            (12, u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize)
        }
        v => return Err(not(&format!("format version {v}"))),
    };
    if declared > bytes.len() - prefix {
        return Err(not(&format!("header of {declared} bytes in a file of {}", bytes.len())));
    }
    npyz::NpyFile::new(bytes).map_err(|e| Error::input(format!("{shown}: not a .npy file ({e})")))
}

/// Read a 2D or 3D `.npy` array as f32 values in C order, with its shape. Every failure is
/// bad input: a one-line message naming the file and what is allowed.
pub fn read_array(path: &Path, role: ArrayRole) -> Result<(Vec<usize>, Vec<f32>)> {
    let shown = path.display();
    let bytes = fs::read(path).map_err(|e| Error::user_io(path, e))?;
    let npy = npy_file(&bytes, &shown)?;
    let shape: Vec<usize> = npy.shape().iter().map(|&v| v as usize).collect();
    if !(2..=3).contains(&shape.len()) || shape.contains(&0) {
        return Err(Error::input(format!("{shown}: shape {shape:?}: expected a non-empty 2D or 3D array")));
    }
    let fortran = npy.order() == npyz::Order::Fortran;
    let npyz::DType::Plain(ts) = npy.dtype() else {
        return Err(Error::input(format!("{shown}: structured dtype: expected a plain numeric array")));
    };
    let code = ts.to_string();
    let kind = &code[1..];
    // The declared shape must fit in the file before anything is allocated for it.
    let values = shape.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
    let item = match kind {
        "u1" | "b1" => 1,
        "f4" => 4,
        "f8" => 8,
        _ => 0,
    };
    if item > 0 && values.and_then(|n| n.checked_mul(item)).is_none_or(|b| b > bytes.len()) {
        return Err(Error::input(format!(
            "{shown}: shape {shape:?} of {code} needs more bytes than the file's {} (truncated or a damaged header)",
            bytes.len()
        )));
    }
    let truncated = |e: std::io::Error| Error::input(format!("{shown}: truncated or unreadable data ({e})"));
    let mut data: Vec<f32> = match (kind, role) {
        ("u1", ArrayRole::GroundTruth) => {
            npy.into_vec::<u8>().map_err(truncated)?.into_iter().map(|v| (v != 0) as u8 as f32).collect()
        }
        ("u1", ArrayRole::Probability) => {
            npy.into_vec::<u8>().map_err(truncated)?.into_iter().map(|v| v as f32 / 255.0).collect()
        }
        ("b1", ArrayRole::GroundTruth) => {
            npy.into_vec::<bool>().map_err(truncated)?.into_iter().map(|v| v as u8 as f32).collect()
        }
        ("f4", _) => npy.into_vec::<f32>().map_err(truncated)?,
        ("f8", _) => npy.into_vec::<f64>().map_err(truncated)?.into_iter().map(|v| v as f32).collect(),
        _ => {
            let allowed = match role {
                ArrayRole::GroundTruth => "uint8, bool, float32, float64",
                ArrayRole::Probability => "float32, float64, uint8 (read as v/255)",
            };
            return Err(Error::input(format!("{shown}: dtype {code} is not supported (allowed: {allowed})")));
        }
    };
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(Error::input(format!("{shown}: value {} at flat index {i} is not finite", data[i])));
    }
    if role == ArrayRole::Probability {
        if let Some(i) = data.iter().position(|v| !(0.0..=1.0).contains(v)) {
            return Err(Error::input(format!(
                "{shown}: value {} at flat index {i} is not a probability in [0, 1]",
                data[i]
            )));
        }
    } else {
        data.iter_mut().for_each(|v| *v = (*v > 0.5) as u8 as f32);
    }
    if fortran {
        data = fortran_to_c(&data, &shape);
    }
    Ok((shape, data))
}

/// Reorder a Fortran-order (first axis fastest) array into C order.
fn fortran_to_c<T: Copy + Default>(data: &[T], shape: &[usize]) -> Vec<T> {
    let n = data.len();
    let mut out = vec![T::default(); n];
    let mut idx = vec![0usize; shape.len()];
    for v in out.iter_mut() {
        // idx is the C-order multi-index of this output; find its Fortran offset.
        let mut f = 0;
        for a in (0..shape.len()).rev() {
            f = f * shape[a] + idx[a];
        }
        *v = data[f];
        for a in (0..shape.len()).rev() {
            idx[a] += 1;
            if idx[a] < shape[a] {
                break;
            }
            idx[a] = 0;
        }
    }
    out
}

/// Read a float32 or float64 `.npy` array of 1 to 3 axes as f64 values in C order, with its
/// shape; values are returned as stored (non-finite ones included: a point cloud marks rays
/// without return with NaN). The declared shape is checked against the file first.
pub fn read_float_array(path: &Path) -> Result<(Vec<usize>, Vec<f64>)> {
    let shown = path.display();
    let bytes = fs::read(path).map_err(|e| Error::user_io(path, e))?;
    let npy = npy_file(&bytes, &shown)?;
    let shape: Vec<usize> = npy.shape().iter().map(|&v| v as usize).collect();
    if !(1..=3).contains(&shape.len()) {
        return Err(Error::input(format!("{shown}: shape {shape:?}: expected 1 to 3 axes")));
    }
    let npyz::DType::Plain(ts) = npy.dtype() else {
        return Err(Error::input(format!(
            "{shown}: structured dtype: expected a plain float32 or float64 array"
        )));
    };
    let code = ts.to_string();
    let item = match &code[1..] {
        "f4" => 4,
        "f8" => 8,
        _ => {
            return Err(Error::input(format!(
                "{shown}: dtype {code} is not supported (allowed: float32, float64)"
            )));
        }
    };
    let values = shape.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
    if values.and_then(|n| n.checked_mul(item)).is_none_or(|b| b > bytes.len()) {
        return Err(Error::input(format!(
            "{shown}: shape {shape:?} of {code} needs more bytes than the file's {} (truncated or a damaged header)",
            bytes.len()
        )));
    }
    let fortran = npy.order() == npyz::Order::Fortran;
    let truncated = |e: std::io::Error| Error::input(format!("{shown}: truncated or unreadable data ({e})"));
    let data: Vec<f64> = if item == 4 {
        npy.into_vec::<f32>().map_err(truncated)?.into_iter().map(f64::from).collect()
    } else {
        npy.into_vec::<f64>().map_err(truncated)?
    };
    let data = if fortran { fortran_to_c(&data, &shape) } else { data };
    Ok((shape, data))
}

/// Read a float32 `.npy` array of shape (N, 3) (or empty), as in `scans/`.
pub fn read_points_npy(path: &Path) -> Result<Vec<[f32; 3]>> {
    let bytes = fs::read(path).map_err(|e| Error::user_io(path, e))?;
    let npy = npy_file(&bytes, &path.display())?;
    let shape = npy.shape().to_vec();
    let ok_shape = (shape.len() == 2 && shape[1] == 3) || (shape.len() == 1 && shape[0] == 0);
    if !ok_shape {
        return Err(Error::input(format!("{}: shape {:?}, expected (N, 3)", path.display(), shape)));
    }
    if shape[0].checked_mul(12).is_none_or(|b| b > bytes.len() as u64) {
        return Err(Error::input(format!(
            "{}: shape {shape:?} needs more bytes than the file's {} (truncated or a damaged header)",
            path.display(),
            bytes.len()
        )));
    }
    let data: Vec<f32> = npy
        .into_vec()
        .map_err(|e| Error::input(format!("{}: expected float32 data: {e}", path.display())))?;
    Ok(data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Binary little-endian PLY with one vertex per point (CloudCompare, MeshLab).
pub fn write_ply(path: &Path, points: &[[f32; 3]], comment: &str) -> Result<()> {
    write_atomic(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment {comment}\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            points.len()
        )?;
        for p in points {
            for v in p {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        Ok(())
    })
}

/// Binary little-endian PLY with one coloured vertex per point (`red`, `green`, `blue` as
/// uchar, as CloudCompare and MeshLab read them).
pub fn write_ply_rgb(path: &Path, points: &[([f32; 3], [u8; 3])], comment: &str) -> Result<()> {
    write_atomic(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment {comment}\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
            points.len()
        )?;
        for (p, c) in points {
            for v in p {
                w.write_all(&v.to_le_bytes())?;
            }
            w.write_all(c)?;
        }
        Ok(())
    })
}

/// An RGB image to be saved as PNG.
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixel bytes, 3 per pixel (R, G, B), row by row from the top.
    pub rgb: Vec<u8>,
}

impl Image {
    /// An image filled with colour `fill`.
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Image { width, height, rgb: fill.repeat(width * height) }
    }

    /// Set pixel (x, y), y counted down from the top row, to colour `c`; pixels outside are ignored.
    #[inline]
    pub fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = 3 * (y * self.width + x);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Write the image as a PNG file at `path`, atomically; errors on I/O.
    pub fn save(&self, path: &Path) -> Result<()> {
        let img = image::RgbImage::from_raw(self.width as u32, self.height as u32, self.rgb.clone())
            .expect("buffer size");
        write_atomic(path, |w| img.write_to(w, image::ImageFormat::Png).map_err(std::io::Error::other))
    }
}

/// Write `v` as pretty-printed JSON with a trailing newline, atomically (`write_atomic`); errors on I/O.
pub fn write_json(path: &Path, v: &serde_json::Value) -> Result<()> {
    write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, v)?;
        writeln!(w)
    })
}

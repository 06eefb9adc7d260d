//! NPY scans: (N, 3) or (N, 4) points, (H, W, 3) or (H, W, 4) organized (rows of beams).

use super::{Builder, Cloud};
use std::path::Path;
use sylva_core::error::{Error, Result};

pub(super) fn read(path: &Path) -> Result<Cloud> {
    let (shape, data) = sylva_env::io::read_float_array(path)?;
    let (organized, cols) = match shape[..] {
        [_, c @ (3 | 4)] => (None, c),
        [h, w, c @ (3 | 4)] => (Some((w, h)), c),
        _ => {
            return Err(Error::input(format!(
                "{}: shape {shape:?}: expected (N, 3), (N, 4), (H, W, 3) or (H, W, 4) points",
                path.display()
            )));
        }
    };
    let mut b = Builder::new(organized);
    for p in data.chunks_exact(cols) {
        b.push([p[0], p[1], p[2]]);
    }
    Ok(b.finish())
}

//! Atomic output: a folder staged under a temporary name and renamed into place, and files
//! written beside their final name and renamed, so that every output appears whole or not at
//! all (a failed or interrupted run leaves nothing half-written).

use crate::error::{Error, Result};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// An output folder written under a temporary name and renamed into place on `commit`, so a
/// failure never leaves a half-written result. Dropped without commit, it removes itself.
pub struct OutDir {
    /// Staging folder the results are written into.
    pub tmp: PathBuf,
    /// Final path, where `commit` renames the staging folder.
    pub dest: PathBuf,
    committed: bool,
}

impl OutDir {
    /// Check `dest` (must not be a file, nor a non-empty folder unless `replace`) and create
    /// the staging folder beside it.
    pub fn create(dest: &Path, replace: bool) -> Result<OutDir> {
        let shown = dest.display();
        if dest.is_file() {
            return Err(Error::input(format!(
                "--out {shown}: exists and is a file (give a folder path that does not exist)"
            )));
        }
        if dest.is_dir() && !replace && fs::read_dir(dest).map(|mut d| d.next().is_some()).unwrap_or(true) {
            return Err(Error::input(format!(
                "--out {shown}: folder exists and is not empty (give a new path)"
            )));
        }
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent)
            .map_err(|e| Error::input(format!("--out {shown}: cannot create {}: {e}", parent.display())))?;
        let name =
            dest.file_name().ok_or_else(|| Error::input(format!("--out {shown}: not a folder name")))?;
        let tmp = parent.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
        let _ = fs::remove_dir_all(&tmp);
        fs::create_dir(&tmp)
            .map_err(|e| Error::input(format!("--out {shown}: cannot write in {}: {e}", parent.display())))?;
        Ok(OutDir { tmp, dest: dest.to_path_buf(), committed: false })
    }

    /// Path of the file `name` inside the staging folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    /// Move the finished folder into place.
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.dest.is_dir() {
            fs::remove_dir_all(&self.dest)
                .map_err(|e| Error::io(format!("replacing {}", self.dest.display()), e))?;
        }
        fs::rename(&self.tmp, &self.dest)
            .map_err(|e| Error::io(format!("renaming into {}", self.dest.display()), e))?;
        self.committed = true;
        Ok(self.dest.clone())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Write a file atomically: to `path.tmp`, then rename.
pub fn write_atomic(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = path
        .with_extension(format!("{}.tmp", path.extension().map(|e| e.to_string_lossy()).unwrap_or_default()));
    let ctx = || format!("writing {}", path.display());
    let file = fs::File::create(&tmp).map_err(|e| Error::io(ctx(), e))?;
    let mut w = BufWriter::new(file);
    let res = f(&mut w).and_then(|_| w.flush());
    drop(w);
    if let Err(e) = res {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(ctx(), e));
    }
    fs::rename(&tmp, path).map_err(|e| Error::io(ctx(), e))
}

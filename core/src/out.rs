//! Atomic output: a folder staged under a temporary name and renamed into place, and files
//! written beside their final name and renamed, so that every output appears whole or not at
//! all (a failed or interrupted run leaves nothing half-written).

use crate::error::{Error, Result};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The staging folders and temporary files being written now: what `remove_staging` deletes
/// when a signal ends the process (destructors do not run then).
static STAGING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn staging(path: &Path, on: bool) {
    let mut s = STAGING.lock().unwrap_or_else(|e| e.into_inner());
    if on {
        s.push(path.to_path_buf());
    } else if let Some(i) = s.iter().rposition(|p| p == path) {
        s.swap_remove(i);
    }
}

/// A temporary folder or file that `remove_staging` deletes if a signal ends the process while
/// this guard lives (for staging areas other than `OutDir` and `write_atomic`'s).
pub struct Staged(PathBuf);

impl Staged {
    /// Register `path` until the guard is dropped.
    pub fn new(path: &Path) -> Staged {
        staging(path, true);
        Staged(path.to_path_buf())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        staging(&self.0, false);
    }
}

/// An advisory lock on a folder, held while the value lives and released by the system when
/// the process ends however it ends (`kill -9` included): `DIR/.lock`, which holds the
/// holder's pid for the message another process gets.
pub struct FolderLock {
    _file: fs::File,
}

impl FolderLock {
    /// Lock `dir` (which must exist) for `what` (e.g. `sylva train`); errors when another
    /// process holds it, naming its pid.
    pub fn acquire(dir: &Path, what: &str) -> Result<FolderLock> {
        let p = dir.join(".lock");
        let mut file = fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&p)
            .map_err(|e| Error::io(format!("opening {}", p.display()), e))?;
        match file.try_lock() {
            Ok(()) => {
                file.set_len(0)
                    .and_then(|_| writeln!(file, "{}", std::process::id()))
                    .map_err(|e| Error::io(format!("writing {}", p.display()), e))?;
                Ok(FolderLock { _file: file })
            }
            Err(fs::TryLockError::WouldBlock) => {
                let pid = fs::read_to_string(&p).unwrap_or_default();
                let pid = pid.trim();
                let holder = if pid.is_empty() { String::new() } else { format!(" (pid {pid})") };
                Err(Error::input(format!(
                    "{}: in use by another {what}{holder}; wait for it to end, or stop it",
                    dir.display()
                )))
            }
            Err(fs::TryLockError::Error(e)) => Err(Error::io(format!("locking {}", p.display()), e)),
        }
    }
}

/// Remove every staging folder and temporary file still being written (the signal thread
/// calls it before ending the process), so that an interrupted command leaves nothing behind.
pub fn remove_staging() {
    let s = STAGING.lock().unwrap_or_else(|e| e.into_inner());
    for p in s.iter() {
        // Worker threads may still be adding files: retry a few times.
        for _ in 0..5 {
            let gone = if p.is_dir() { fs::remove_dir_all(p) } else { fs::remove_file(p) };
            if gone.is_ok() || !p.exists() {
                break;
            }
        }
    }
}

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
        staging(&tmp, true);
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
        staging(&self.tmp, false);
        self.committed = true;
        Ok(self.dest.clone())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
            staging(&self.tmp, false);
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
    staging(&tmp, true);
    let mut w = BufWriter::new(file);
    let res = f(&mut w).and_then(|_| w.flush());
    drop(w);
    let res = res.and_then(|_| fs::rename(&tmp, path));
    if res.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    staging(&tmp, false);
    res.map_err(|e| Error::io(ctx(), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_locked_folder_refuses_a_second_holder_until_the_first_is_gone() {
        let d = std::env::temp_dir().join(format!("sylva-lock-{}", std::process::id()));
        fs::create_dir_all(&d).unwrap();
        let first = FolderLock::acquire(&d, "sylva train").unwrap();
        let e = FolderLock::acquire(&d, "sylva train").err().unwrap().to_string();
        assert!(
            e.contains("in use by another sylva train")
                && e.contains(&format!("(pid {})", std::process::id())),
            "{e}"
        );
        drop(first);
        let again = FolderLock::acquire(&d, "sylva train");
        assert!(again.is_ok());
        drop(again);
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn remove_staging_deletes_what_is_being_written_and_nothing_else() {
        let d = std::env::temp_dir().join(format!("sylva-staging-{}", std::process::id()));
        let (keep, part) = (d.join("keep"), d.join("part"));
        fs::create_dir_all(&keep).unwrap();
        fs::create_dir_all(&part).unwrap();
        fs::write(part.join("x"), b"1").unwrap();
        let guard = Staged::new(&part);
        remove_staging();
        assert!(keep.is_dir() && !part.exists());
        drop(guard);
        let _ = fs::remove_dir_all(&d);
    }
}

//! Errors: `Input` is the user's fault (bad config, flag, file) and maps to exit code 2;
//! `Io` is the environment's (disk full, permissions on an intermediate file).

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad user input: a one-line message naming the file/key and what is allowed.
    #[error("{0}")]
    Input(String),
    #[error("{context}: {source}")]
    Io {
        context: String,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }

    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io { context: context.into(), source }
    }

    /// An I/O failure on a file the user named is bad input (missing file, unreadable path).
    pub fn user_io(path: &Path, source: std::io::Error) -> Self {
        Error::Input(format!("{}: {}", path.display(), source))
    }

    pub fn is_input(&self) -> bool {
        matches!(self, Error::Input(_))
    }
}

/// Range check used by every config's `validate`: names the file and key, and what is allowed.
pub fn check_range<T: PartialOrd + std::fmt::Display + Copy>(
    file: &str,
    key: &str,
    value: T,
    lo: T,
    hi: T,
) -> Result<()> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(Error::input(format!("{file}: `{key}` = {value} is out of range (allowed {lo} ..= {hi})")))
    }
}

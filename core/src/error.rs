//! Errors. Every variant but `Io` is the user's fault (a bad config, flag, file, array or
//! checkpoint) and carries a one-line message naming the file or key and what is allowed; `Io`
//! is the environment's (disk full, permissions on an intermediate file). The binary maps them
//! to exit codes (2 for bad input, 1 otherwise); the library only reports them.

use std::path::Path;

/// What went wrong, typed so that a caller can match on it; `Display` is the one-line message.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A number outside its allowed range.
    #[error("{file}: `{key}` = {value} is out of range (allowed {allowed})")]
    OutOfRange {
        /// The file, flag group or command the value came from.
        file: String,
        /// The key or flag.
        key: String,
        /// The value given.
        value: String,
        /// The allowed range, e.g. `1 ..= 256`.
        allowed: String,
    },
    /// A config file that does not parse (bad TOML, an unknown key or a wrong type); `line` is
    /// 1-based where the parser knows it.
    #[error("{}", match line { Some(l) => format!("{file}:{l}: {message}"), None => format!("{file}: {message}") })]
    Config {
        /// The file (or preset) that was parsed.
        file: String,
        /// Where in it, when known.
        line: Option<usize>,
        /// The parser's message, on one line.
        message: String,
    },
    /// A file the user named that cannot be read (missing, unreadable, a folder).
    #[error("{}: {source}", path.display())]
    UserFile {
        /// The file as the user named it.
        path: std::path::PathBuf,
        /// Why it cannot be read.
        #[source]
        source: std::io::Error,
    },
    /// Any other bad input: a one-line message naming the file/key and what is allowed.
    #[error("{0}")]
    Input(String),
    /// A failure of the environment rather than of the input.
    #[error("{context}: {source}")]
    Io {
        /// What was being done (e.g. `writing out/map.npy`).
        context: String,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
}

/// `text` as one line of at most 500 characters: line breaks and the indentation after them
/// become one space (parsers' messages quote multi-line input and draw carets under it), and
/// a longer text is cut with `…`.
pub fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len().min(512));
    for (i, line) in text.lines().map(str::trim_end).filter(|l| !l.trim().is_empty()).enumerate() {
        if i > 0 {
            out.push(' ');
        }
        out.push_str(if i > 0 { line.trim_start() } else { line });
    }
    if out.chars().count() > 500 {
        out = out.chars().take(499).collect::<String>() + "…";
    }
    out
}

/// sylva's result type.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Bad input with a one-line message.
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(one_line(&msg.into()))
    }

    /// A failure of the environment while doing `context`.
    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io { context: context.into(), source }
    }

    /// An I/O failure on a file the user named is bad input (missing file, unreadable path).
    pub fn user_io(path: &Path, source: std::io::Error) -> Self {
        Error::UserFile { path: path.to_path_buf(), source }
    }

    /// Whether the user's input caused it (exit code 2 in the binary).
    pub fn is_input(&self) -> bool {
        !matches!(self, Error::Io { .. })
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
        Err(Error::OutOfRange {
            file: file.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            allowed: format!("{lo} ..= {hi}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_are_one_line_and_typed() {
        let e = check_range("a.toml", "map.res", 0.0, 0.01, 1.0).unwrap_err();
        assert_eq!(e.to_string(), "a.toml: `map.res` = 0 is out of range (allowed 0.01 ..= 1)");
        assert!(matches!(&e, Error::OutOfRange { key, .. } if key == "map.res") && e.is_input());
        assert!(check_range("a.toml", "n", 3, 1, 3).is_ok());
        let c =
            Error::Config { file: "w.toml".into(), line: Some(4), message: "unknown field `sise`".into() };
        assert_eq!(c.to_string(), "w.toml:4: unknown field `sise`");
        let missing = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let u = Error::user_io(Path::new("x.npy"), missing);
        assert_eq!(u.to_string(), "x.npy: No such file");
        assert!(u.is_input());
        let io = Error::io("writing out/map.npy", std::io::Error::other("disk full"));
        assert!(!io.is_input());
        let quoted = Error::input("a.npy: syntax error\n  |\n1 | {'descr':\n  |     ^---\n");
        assert_eq!(quoted.to_string(), "a.npy: syntax error | 1 | {'descr': |     ^---");
        let long = Error::input("x".repeat(2000)).to_string();
        assert_eq!((long.chars().count(), long.ends_with('…')), (500, true));
    }
}

//! One error type for the whole crate. Every error renders as a single line that names the file
//! (when there is one) and the problem, e.g. `data/Encoders20.npz: missing array "counts"`.

use std::path::{Path, PathBuf};

/// A gridslam error: what went wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A problem with one input or output file.
    #[error("{}: {msg}", path.display())]
    File { path: PathBuf, msg: String },
    /// A problem not tied to one file (bad arguments, bad configuration values, ...).
    #[error("{0}")]
    Msg(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An error about `path`.
    pub fn file(path: impl AsRef<Path>, msg: impl std::fmt::Display) -> Self {
        Error::File {
            path: path.as_ref().to_path_buf(),
            msg: one_line(&msg.to_string()),
        }
    }

    /// An error that names no file.
    pub fn msg(msg: impl std::fmt::Display) -> Self {
        Error::Msg(one_line(&msg.to_string()))
    }
}

/// Folds a multi-line message onto one line so the CLI always prints one line.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Attaches a file path to any error-like value.
pub trait WithPath<T> {
    fn with_path(self, path: impl AsRef<Path>) -> Result<T>;
}

impl<T, E: std::fmt::Display> WithPath<T> for std::result::Result<T, E> {
    fn with_path(self, path: impl AsRef<Path>) -> Result<T> {
        self.map_err(|e| Error::file(path, e))
    }
}

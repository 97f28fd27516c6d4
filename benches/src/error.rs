//! The error type of the benchmark binaries.

use std::fmt;
use std::path::{Path, PathBuf};

/// Why a benchmark could not run or could not write its results.
#[derive(Debug)]
pub enum BenchError {
    /// A file or socket operation failed.
    Io {
        /// What was being done, e.g. "reading /proc/cpuinfo".
        context: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A child process (echo child, rt-loop, plant-sim, cyclictest) failed or misbehaved.
    Child {
        /// Which child.
        name: String,
        /// What went wrong.
        detail: String,
    },
    /// The transport under test failed.
    Transport(String),
    /// A file could not be parsed.
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        detail: String,
    },
    /// An option or input is out of range, or a required file is missing.
    Config(String),
    /// Drawing the plot failed.
    Plot(String),
}

impl BenchError {
    /// An I/O error with its context.
    pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> Self {
        let context = context.into();
        move |source| Self::Io { context, source }
    }

    /// An I/O error on a path.
    pub fn io_path(action: &str, path: &Path) -> impl FnOnce(std::io::Error) -> Self {
        Self::io(format!("{action} {}", path.display()))
    }

    /// A child failure.
    pub fn child(name: impl Into<String>, detail: impl Into<String>) -> Self {
        Self::Child {
            name: name.into(),
            detail: detail.into(),
        }
    }

    /// A parse failure.
    pub fn parse(path: &Path, detail: impl fmt::Display) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            detail: detail.to_string(),
        }
    }
}

impl fmt::Display for BenchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { context, source } => write!(f, "{context}: {source}"),
            Self::Child { name, detail } => write!(f, "{name}: {detail}"),
            Self::Transport(m) => write!(f, "transport: {m}"),
            Self::Parse { path, detail } => write!(f, "{}: {detail}", path.display()),
            Self::Config(m) => write!(f, "{m}"),
            Self::Plot(m) => write!(f, "plot: {m}"),
        }
    }
}

impl std::error::Error for BenchError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

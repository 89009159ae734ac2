//! The crate's error type: every failure is a value with a one-line message, never a panic.

use std::path::PathBuf;

/// Everything that can go wrong in ssgd.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Operands whose shapes do not fit the operation.
    #[error("shape error in {op}: {msg}")]
    Shape {
        /// The operation that rejected its operands.
        op: &'static str,
        /// What did not fit.
        msg: String,
    },
    /// A weight file that is missing a tensor, holds one of the wrong shape, or is not safetensors.
    #[error("weights: {0}")]
    Weights(String),
    /// A GPU problem: no adapter, device creation, a validation error, a buffer over the limits.
    #[error("gpu: {0}")]
    Gpu(String),
    /// A network produced NaN or infinite values (broken or diverged weights, or an input far
    /// outside what they were trained on); the stage that made them and the tensor are named.
    #[error("{stage}: {count} non-finite value(s) (NaN or infinity) in {tensor}, the first at index {first}; are the weights broken?")]
    NonFinite {
        /// The stage whose output it is.
        stage: &'static str,
        /// The tensor.
        tensor: String,
        /// How many values are not finite.
        count: usize,
        /// The flat index of the first.
        first: usize,
    },
    /// Invalid user input (files, options, values).
    #[error("{0}")]
    Input(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

impl Error {
    /// A shape error of operation `op`.
    pub fn shape(op: &'static str, msg: impl Into<String>) -> Self {
        Error::Shape { op, msg: msg.into() }
    }

    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }

    /// A GPU error: `what` failed because of `cause`, whose report (wgpu's are several lines, with
    /// "Caused by:") is folded into one line.
    pub fn gpu(what: &str, cause: impl std::fmt::Display) -> Self {
        Error::Gpu(format!("{what}: {}", one_line(&cause.to_string())))
    }
}

/// A multi-line report as one line: its non-empty lines, trimmed, joined by ": " ("Caused by:"
/// lines dropped, their content kept).
pub fn one_line(report: &str) -> String {
    report
        .lines()
        .map(|l| l.trim().trim_end_matches(':'))
        .filter(|l| !l.is_empty() && *l != "Caused by")
        .collect::<Vec<_>>()
        .join(": ")
}

/// Result with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    #[test]
    fn wgpu_reports_fold_into_one_line() {
        let report = "Validation Error\n\nCaused by:\n  Buffer with 'ssgd upload' label is invalid\n";
        let e = super::Error::gpu("cannot fill an upload buffer", report).to_string();
        assert_eq!(
            e,
            "gpu: cannot fill an upload buffer: Validation Error: Buffer with 'ssgd upload' label is invalid"
        );
    }
}

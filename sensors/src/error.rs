//! The sensors crate's error type: every variant names the file, topic or field at fault.

use std::path::PathBuf;

/// Errors from camera models, rig files, frames and logs.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error (in the message, not chained, so it prints once).
        cause: std::io::Error,
    },
    /// A rig or camera file is malformed: a field is missing, has the wrong type or a nonsense value.
    #[error("{file}: field `{field}`: {reason}")]
    BadField {
        /// The file (or "<memory>").
        file: String,
        /// Dotted path of the field, e.g. `cameras.thermal.fx`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A JSON document could not be parsed at all.
    #[error("{file}: not valid JSON: {reason}")]
    BadJson {
        /// The file.
        file: String,
        /// The parser's message (with line and column).
        reason: String,
    },
    /// An image does not have the size its camera says.
    #[error("{what}: image is {got_w}x{got_h} but the {camera} camera is {want_w}x{want_h}")]
    SizeMismatch {
        /// Topic or file of the image.
        what: String,
        /// Which camera of the rig.
        camera: String,
        /// Width received.
        got_w: u32,
        /// Height received.
        got_h: u32,
        /// Width expected.
        want_w: u32,
        /// Height expected.
        want_h: u32,
    },
    /// An image encoding this reader does not handle.
    #[error("{what}: unknown or unsupported image encoding `{encoding}`")]
    UnknownEncoding {
        /// Topic or file of the image.
        what: String,
        /// The encoding string.
        encoding: String,
    },
    /// A message or image payload is malformed.
    #[error("{what}: {reason}")]
    BadMessage {
        /// Topic (and stamp) or file of the message.
        what: String,
        /// What is wrong.
        reason: String,
    },
    /// A log (MCAP bag or dataset folder) is malformed or cut off.
    #[error("{path}: {reason}")]
    BadLog {
        /// The log file or folder.
        path: PathBuf,
        /// What is wrong, with the byte offset where known.
        reason: String,
    },
}

/// Result alias for the sensors crate.
pub type Result<T, E = SensorError> = std::result::Result<T, E>;

impl SensorError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SensorError::Io { path: path.into(), cause: source }
    }

    /// A bad field in `file`.
    pub fn field(file: impl Into<String>, field: impl Into<String>, reason: impl Into<String>) -> Self {
        SensorError::BadField { file: file.into(), field: field.into(), reason: reason.into() }
    }
}

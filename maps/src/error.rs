//! The maps crate's error type: every variant names the file or field at fault and carries the numbers.

use std::path::PathBuf;

/// Errors from building, saving, loading, querying and exporting voxel maps.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error (in the message, not chained, so it prints once).
        cause: std::io::Error,
    },
    /// The file does not start with the `.smap` magic bytes.
    #[error("{path}: not a spectramap map (.smap): the first bytes are {found:02x?}, expected {expected:02x?}")]
    BadMagic {
        /// The file.
        path: PathBuf,
        /// The bytes found.
        found: Vec<u8>,
        /// The magic expected.
        expected: Vec<u8>,
    },
    /// The file's format version is not one this build reads.
    #[error("{path}: .smap format version {found} is not supported (this build reads version {supported})")]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// The file is shorter (or longer) than its own length field says.
    #[error("{path}: truncated or damaged: the length field says {expected} bytes, the file has {actual}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Length the file claims, bytes.
        expected: u64,
        /// Length on disk, bytes.
        actual: u64,
    },
    /// The checksum over the file's contents does not match the stored one.
    #[error("{path}: corrupted: CRC-32 stored {saved:#010x}, computed {computed:#010x}")]
    Checksum {
        /// The file.
        path: PathBuf,
        /// Checksum stored in the file.
        saved: u32,
        /// Checksum of the bytes read.
        computed: u32,
    },
    /// A structural field of the file is inconsistent (checked after the checksum passed).
    #[error("{path}: malformed at byte {offset}: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// Byte offset of the field.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A configuration value is out of range.
    #[error("config field `{field}`: {reason}")]
    BadConfig {
        /// Dotted field name, e.g. `map.voxel_size_m`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A fused cloud cannot be integrated as given.
    #[error("fused cloud at {stamp}: {reason}")]
    BadCloud {
        /// The cloud's stamp.
        stamp: sensors::Stamp,
        /// What is wrong with it.
        reason: String,
    },
    /// A pose is unusable (not finite).
    #[error("pose `{name}` is not finite")]
    BadPose {
        /// The pose's name.
        name: String,
    },
    /// An export could not be produced.
    #[error("export to {path}: {reason}")]
    Export {
        /// The output file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

impl MapError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        MapError::Io { path: path.into(), cause: source }
    }
}

/// Result alias of the maps crate.
pub type Result<T> = std::result::Result<T, MapError>;

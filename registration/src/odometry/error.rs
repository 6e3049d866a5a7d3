//! Errors of the odometry (only its configuration can be wrong: tracking reports bad frames in
//! its results instead of failing).

/// What went wrong in the odometry.
#[derive(Debug, thiserror::Error)]
pub enum OdometryError {
    /// A configuration value is out of range.
    #[error("bad odometry configuration: {field}: {why}")]
    Config {
        /// The `odometry.*` field.
        field: String,
        /// Why it is wrong, with the value.
        why: String,
    },
}

impl OdometryError {
    /// A configuration error naming its field.
    pub fn config(field: impl Into<String>, why: impl Into<String>) -> Self {
        OdometryError::Config { field: field.into(), why: why.into() }
    }
}

/// Result alias of the odometry.
pub type Result<T> = std::result::Result<T, OdometryError>;

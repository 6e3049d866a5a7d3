//! The calib crate's error type: every variant names the camera, file or field at fault.

use std::path::PathBuf;

/// Errors from reading calibration images, detecting the board and calibrating.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// A folder or image could not be read.
    #[error("{camera} camera: {path}: {reason}")]
    Read {
        /// Which camera (`rgb`, `thermal`, `uv`).
        camera: String,
        /// The folder or file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// An image does not have the size of the other images of its camera.
    #[error("{camera} camera: {file}: image is {got_w}x{got_h} but this camera's images are {want_w}x{want_h}")]
    SizeMismatch {
        /// Which camera.
        camera: String,
        /// The image (file stem or path).
        file: String,
        /// Width received, pixels.
        got_w: u32,
        /// Height received, pixels.
        got_h: u32,
        /// Width expected, pixels.
        want_w: u32,
        /// Height expected, pixels.
        want_h: u32,
    },
    /// A camera has fewer usable views than the calibration needs.
    #[error(
        "{camera} camera: only {usable} usable views of the board (need at least {needed}); refusing to write a poor calibration. {detail}"
    )]
    TooFewViews {
        /// Which camera.
        camera: String,
        /// Views where the board was detected (and not dropped as outliers).
        usable: usize,
        /// The minimum (`CalibConfig::min_views`).
        needed: usize,
        /// Why the other views were rejected, summarised.
        detail: String,
    },
    /// No camera has any images.
    #[error("no images: give at least one of the rgb, thermal, uv folders with board images")]
    NoImages,
    /// The optimisation did not produce a usable result.
    #[error("{camera} camera: calibration failed: {reason}")]
    Failed {
        /// Which camera (or `rig` for the joint step).
        camera: String,
        /// Why.
        reason: String,
    },
    /// An error from the sensors crate (board.json, rig JSON, writing files).
    #[error(transparent)]
    Sensor(#[from] sensors::SensorError),
    /// Writing a report image or file failed.
    #[error("{path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// Result alias for the calib crate.
pub type Result<T, E = CalibError> = std::result::Result<T, E>;

//! # calib
//!
//! The multispectral circle-grid detector and the intrinsic and joint extrinsic calibration of
//! the rig's RGB, thermal and UV cameras from one board all three spectra see.

pub mod detect;
pub mod error;

pub use error::{CalibError, Result};
pub mod dataset;
pub mod bundle;
pub mod lm;
pub mod projection;
pub mod bias;
pub mod zhang;
pub mod config;
pub mod intrinsics;
pub mod extrinsics;
pub mod pipeline;
pub mod report;

pub use config::CalibConfig;
pub use pipeline::{calibrate_rig, CalibInput, CalibResult};
pub use report::CalibReport;
pub mod evaluate;

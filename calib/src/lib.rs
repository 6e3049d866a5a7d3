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

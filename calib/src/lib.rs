//! # calib
//!
//! The multispectral circle-grid detector and the intrinsic and joint extrinsic calibration of
//! the rig's RGB, thermal and UV cameras from one board all three spectra see (issue 4).
//!
//! Entry point: [`calibrate_rig`]`(&`[`CalibInput`]`{ board, rgb, thermal, uv }, &`[`CalibConfig`]`)`
//! returns a [`CalibResult`] with `rig: Option<sensors::Rig>` (present when an RGB camera was
//! calibrated; `cam_from_rgb` of thermal and UV from the joint optimisation), `cameras` (every
//! calibrated camera, with `rms_px`, `std` and `cam_from_rgb_std` in its `extra` map), the
//! [`CalibReport`] (`report.json`) and the overlays [`report::write_report`] draws. Images are
//! `(file stem, sensors::Image<f32>)` grey in any units; [`dataset::load_folder`] reads a folder.
//!
//! The stages, one file each: [`detect`] (top-hat hole scores, blobs, grid ordering, sub-pixel
//! centres), [`zhang`] (closed-form start), [`lm`] + [`bundle`] + [`projection`] (Levenberg-
//! Marquardt over intrinsics and poses), [`intrinsics`] (per camera, outlier views, perspective
//! bias via [`bias`]), [`extrinsics`] (joint over all cameras and views), [`pipeline`] (the
//! method end to end), [`report`], and [`evaluate`] (errors against ground truth).

pub mod bias;
pub mod bundle;
pub mod config;
pub mod dataset;
pub mod detect;
pub mod error;
pub mod evaluate;
pub mod extrinsics;
pub mod intrinsics;
pub mod lm;
pub mod pipeline;
pub mod projection;
pub mod report;
pub mod zhang;

pub use config::CalibConfig;
pub use error::{CalibError, Result};
pub use pipeline::{calibrate_rig, CalibInput, CalibResult};
pub use report::CalibReport;

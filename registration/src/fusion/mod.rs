//! Cross-spectral alignment and fusion of one frame (the paper's Sec. II-B/C, issue 8).
//!
//! For each RGB-D pixel with valid depth the [`Fuser`]
//! 1. unprojects it through the undistorted RGB camera (eq. 1, a precomputed LUT),
//! 2. maps it into the thermal and UV cameras with `cam_from_rgb` (eqs. 2-3), moved across the
//!    thermal/UV skew when the rig's motion is known ([`MotionCompensation`]),
//! 3. projects it with each camera's distortion and splats its depth into a z-buffer at that
//!    camera's resolution ([`visibility`]),
//! 4. keeps a sample only where the point is the nearest surface (hidden points get "not
//!    observed", which the paper does not do), sampling each image bilinearly at its own
//!    resolution: temperature in kelvin, raw UV, and the UV score after the Laplacian high-pass
//!    and normalisation ([`uv_preprocess`]),
//! 5. flags hot points and UV traces with eq. 7's thresholds, fixed or automatic ([`highlight`]).
//!
//! Pixels without valid depth stay RGB-only ("bad points"). The output is a
//! [`FusedCloud`](crate::FusedCloud); [`colourise`] turns it into the colours of a [`ColourMode`].
//!
//! ```no_run
//! # fn demo(rig: &sensors::Rig, frame: &sensors::SyncedFrame) -> registration::fusion::Result<()> {
//! use registration::fusion::{colourise, ColourMode, FusionConfig, Fuser};
//! let mut fuser = Fuser::new(rig, &FusionConfig::default())?;
//! let mut cloud = registration::FusedCloud::default();
//! let stats = fuser.fuse(frame.into(), None, &mut cloud)?; // no allocation after the first frame
//! let colours = colourise(&cloud, "rgb-thermal-uv".parse().unwrap());
//! println!("{} points, {} seen by thermal, {} hidden from it", stats.with_depth, stats.seen_thermal, stats.occluded_thermal);
//! # Ok(()) }
//! ```

pub mod align;
pub mod colour;
pub mod config;
pub mod error;
pub mod fuser;
pub mod highlight;
pub mod motion;
pub mod normals;
pub mod simd;
mod texels;
pub mod uv_preprocess;
pub mod visibility;

pub use colour::{colourise, colourise_into, ColourMode};
pub use config::{FusionConfig, HighlightConfig, ThresholdMode, UvNormalisation, UvPreprocessConfig};
pub use error::{FusionError, Result};
pub use fuser::{FuseInput, Fuser, FusionStats};
pub use highlight::Thresholds;
pub use motion::MotionCompensation;
pub use simd::Simd;
pub use uv_preprocess::UvNoiseModel;

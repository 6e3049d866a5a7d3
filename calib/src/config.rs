//! Settings of the calibration, every field with its default.

use serde::{Deserialize, Serialize};

use crate::detect::{DetectConfig, HoleModelFit};
use crate::lm::LmCriteria;

/// Settings of `calibrate_rig`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct CalibConfig {
    /// The board detector's settings.
    pub detect: DetectConfig,
    /// Fewest usable views per camera; fewer is refused (default 4).
    pub min_views: usize,
    /// A view is an outlier when its RMS exceeds this multiple of the median view RMS (default 3).
    pub outlier_factor: f64,
    /// ... and also exceeds this many pixels (default 0.5).
    pub outlier_min_px: f64,
    /// Most views dropped as outliers per camera (default 5).
    pub max_outlier_rounds: usize,
    /// Remove the perspective bias of circle centroids with the first estimate (default true).
    pub correct_perspective_bias: bool,
    /// Stopping rules of Levenberg-Marquardt.
    pub lm: LmCriteria,
    /// The thermal camera's [`DetectConfig::small_hole_px`] (default 3; the other cameras keep
    /// `detect`'s, 2). Measured on the simulator's 25 views (docs/calibration.md, session 5):
    /// thermal edge-hole centre error 0.129 -> 0.094 px with 3 instead of 2, while 3 makes the
    /// far RGB views' small holes worse (0.017 -> 0.022 px).
    pub thermal_small_hole_px: f64,
    /// The thermal camera's [`DetectConfig::hole_model_fit`] (default `edge_holes`; the other
    /// cameras keep `detect`'s, `off`). Measured on the six simulated sets (docs/calibration.md,
    /// session 9, part 2): thermal corner-hole centre error 0.079-0.162 -> 0.061-0.135 px and the
    /// other outline holes' 0.052-0.069 -> 0.048-0.062 px, every set better.
    pub thermal_hole_model_fit: HoleModelFit,
    /// In the joint step, weigh each camera's residuals by 1/σ², σ its measured centre noise
    /// (pixels, `intrinsics::centre_noise`), instead of every pixel alike (default true).
    pub noise_weighting: bool,
    /// Huber threshold on each hole's residual, in units of its camera's measured centre noise;
    /// with `noise_weighting` off, in units of the cameras' mean noise; 0 = plain squared loss
    /// (default 2). Measured on the simulator's seeds 1-4 (docs/calibration.md, session 6): the
    /// thermal principal point error 0.22/0.08/0.11/0.17 -> 0.07/0.05/0.07/0.14 px and rotation
    /// 0.090/0.039/0.031/0.063 -> 0.031/0.010/0.021/0.052 deg; 1.345 and 3 give about the same.
    pub huber_k: f64,
}

impl Default for CalibConfig {
    fn default() -> Self {
        CalibConfig {
            detect: DetectConfig::default(),
            min_views: 4,
            outlier_factor: 3.0,
            outlier_min_px: 0.5,
            max_outlier_rounds: 5,
            correct_perspective_bias: true,
            lm: LmCriteria::default(),
            thermal_small_hole_px: 3.0,
            thermal_hole_model_fit: HoleModelFit::EdgeHoles,
            noise_weighting: true,
            huber_k: 2.0,
        }
    }
}

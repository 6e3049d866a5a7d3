//! Settings of one-frame fusion: the `[fusion]` section of `spectramap.toml`. Every default is
//! written once, here.

use serde::{Deserialize, Serialize};

/// How a highlight threshold (the paper's eq. 7) is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ThresholdMode {
    /// The fixed value of the config (`thermal_threshold_k`, `uv_threshold`).
    Fixed,
    /// From the frame itself: thermal = robust ambient + `thermal_delta_k`; UV = robust z-score.
    Auto,
}

/// Highlighting per eq. 7: which points are "hot" and which are UV traces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HighlightConfig {
    /// Thermal threshold mode (default `auto`).
    pub thermal_mode: ThresholdMode,
    /// Fixed thermal threshold v_thres_thermal, kelvin (default 303.15 K = 30 °C).
    pub thermal_threshold_k: f32,
    /// Auto mode: kelvin above the frame's robust ambient (median) temperature (default 3.0 K).
    pub thermal_delta_k: f32,
    /// UV threshold mode (default `auto`).
    pub uv_mode: ThresholdMode,
    /// Fixed UV threshold v_thres_uv on the UV score (default 3.0 score units).
    pub uv_threshold: f32,
    /// Auto mode: robust z-score (median + z * 1.4826 * MAD of the frame's UV score) above which
    /// a point is a UV trace (default 4.0).
    pub uv_z: f32,
    /// Auto mode: smallest spread (1.4826 * MAD) used, in score units, so that a nearly uniform
    /// frame does not highlight its noise (default 0.5).
    pub uv_min_spread: f32,
    /// Most pixels the robust statistics (median, MAD) are computed on; larger images are
    /// sampled evenly (default 16384).
    pub stats_max_samples: usize,
}

impl Default for HighlightConfig {
    fn default() -> Self {
        HighlightConfig {
            thermal_mode: ThresholdMode::Auto,
            thermal_threshold_k: 303.15,
            thermal_delta_k: 3.0,
            uv_mode: ThresholdMode::Auto,
            uv_threshold: 3.0,
            uv_z: 4.0,
            uv_min_spread: 0.5,
            stats_max_samples: 16384,
        }
    }
}

/// How the sharpened UV image is normalised before thresholding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UvNormalisation {
    /// score = (sharpened - background) / sigma(background): a noise-aware z-score, sigma from
    /// the frame's shot + read noise model sigma^2 = gain * level + read^2 (the default).
    NoiseZ,
    /// score = (sharpened - background) / local noise std (measured per block, robustly).
    LocalContrast,
    /// score = sharpened / max(background, `min_std`) - 1: brightness relative to a flat field.
    FlatField,
    /// score = sharpened (no normalisation).
    None,
}

/// UV preprocessing: denoise, the paper's Laplacian sharpening, a robust local background and a
/// normalisation for weak, noisy indoor UV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UvPreprocessConfig {
    /// Radius of the box filter that denoises the UV image before the high-pass, pixels
    /// (default 2, a 5x5 box; 0 = off).
    pub denoise_radius_px: usize,
    /// Weight w of the Laplacian sharpening `D - w * laplacian(D)` of the denoised image D
    /// (default 0.5; 0 = off).
    pub laplacian_weight: f32,
    /// Normalisation (default `noise-z`).
    pub normalisation: UvNormalisation,
    /// Side of the blocks the local background and noise are measured on, pixels (default 24);
    /// the background of a pixel is a low percentile of the 3x3 blocks around it, interpolated
    /// bilinearly between block centres, so that a trace does not raise it.
    pub block_px: usize,
    /// Percentile (0-1) of the denoised values of 3x3 blocks taken as the background (default 0.3).
    pub background_percentile: f32,
    /// Floor of the noise std (or of the background for flat-field), UV counts (default 0.5).
    pub min_std: f32,
}

impl Default for UvPreprocessConfig {
    fn default() -> Self {
        UvPreprocessConfig {
            denoise_radius_px: 2,
            laplacian_weight: 0.5,
            normalisation: UvNormalisation::NoiseZ,
            block_px: 24,
            background_percentile: 0.3,
            min_std: 0.5,
        }
    }
}

/// Alignment, visibility, normals and highlighting of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// Nearest depth used, metres (default 0.1 m); nearer readings are "bad points".
    pub min_depth_m: f32,
    /// Farthest depth used, metres (default 10.0 m).
    pub max_depth_m: f32,
    /// Visibility: a point is hidden from a camera when it lies farther than the nearest point
    /// projected near it by more than `occlusion_abs_m + occlusion_rel * depth` (default 0.02 m).
    pub occlusion_abs_m: f32,
    /// Depth-proportional part of the occlusion tolerance (default 0.02, i.e. 2 cm per metre).
    pub occlusion_rel: f32,
    /// Mixed thermal pixels: a thermal sample is dropped (not observed) when, within this many
    /// thermal pixels of the four pixels it reads, a pixel sees only a surface farther than the
    /// occlusion tolerance. The thermal camera's blur mixes the two surfaces there, and a
    /// foreground edge (a grab bar before a warm hand print) would take the background's
    /// temperature. 0 turns the test off (default 1).
    pub thermal_edge_radius_px: usize,
    /// Normals: pixel step of the central differences on the depth image (default 2).
    pub normal_step_px: usize,
    /// Normals: a neighbour further than this fraction of the depth is across an edge and not
    /// used (default 0.05).
    pub normal_max_jump_rel: f32,
    /// Compensate the rig's motion during the thermal/UV skew when poses are given (default true).
    pub motion_compensation: bool,
    /// UV preprocessing.
    pub uv: UvPreprocessConfig,
    /// Highlighting (eq. 7).
    pub highlight: HighlightConfig,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            min_depth_m: 0.1,
            max_depth_m: 10.0,
            occlusion_abs_m: 0.02,
            occlusion_rel: 0.02,
            thermal_edge_radius_px: 1,
            normal_step_px: 2,
            normal_max_jump_rel: 0.05,
            motion_compensation: true,
            uv: UvPreprocessConfig::default(),
            highlight: HighlightConfig::default(),
        }
    }
}

impl FusionConfig {
    /// Checks the values make sense; the message names the field (`fusion.<field>`).
    pub fn validate(&self) -> super::Result<()> {
        let bad = |field: &str, why: String| Err(super::FusionError::Config { field: format!("fusion.{field}"), reason: why });
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return bad("max_depth_m", format!("depth range [{}, {}] m is empty", self.min_depth_m, self.max_depth_m));
        }
        if !(self.occlusion_abs_m >= 0.0 && self.occlusion_rel >= 0.0) {
            return bad("occlusion_abs_m", "occlusion tolerances must be >= 0".into());
        }
        if self.thermal_edge_radius_px > 8 {
            return bad("thermal_edge_radius_px", format!("must be 0..=8, got {}", self.thermal_edge_radius_px));
        }
        if self.normal_step_px == 0 || self.normal_step_px > 16 {
            return bad("normal_step_px", format!("must be 1..=16, got {}", self.normal_step_px));
        }
        if self.uv.block_px < 2 || self.uv.block_px > 256 {
            return bad("uv.block_px", format!("must be 2..=256, got {}", self.uv.block_px));
        }
        if self.uv.denoise_radius_px > 16 {
            return bad("uv.denoise_radius_px", format!("must be 0..=16, got {}", self.uv.denoise_radius_px));
        }
        if !(self.uv.background_percentile >= 0.0 && self.uv.background_percentile <= 1.0) {
            return bad("uv.background_percentile", format!("must be in [0, 1], got {}", self.uv.background_percentile));
        }
        if !self.uv.laplacian_weight.is_finite() {
            return bad("uv.laplacian_weight", "must be finite".into());
        }
        if !(self.uv.min_std > 0.0) {
            return bad("uv.min_std", format!("must be > 0, got {}", self.uv.min_std));
        }
        if self.highlight.stats_max_samples < 16 {
            return bad("highlight.stats_max_samples", format!("must be >= 16, got {}", self.highlight.stats_max_samples));
        }
        if !self.highlight.thermal_threshold_k.is_finite() || !self.highlight.thermal_delta_k.is_finite() {
            return bad("highlight.thermal_threshold_k", "must be finite".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip_and_partial_sections() {
        let text = toml::to_string(&FusionConfig::default()).expect("serialise");
        let back: FusionConfig = toml::from_str(&text).expect("parse");
        assert_eq!(back, FusionConfig::default());
        let part: FusionConfig = toml::from_str("occlusion_rel = 0.05\n[highlight]\nthermal_mode = \"fixed\"\n").expect("parse");
        assert_eq!(part.occlusion_rel, 0.05);
        assert_eq!(part.highlight.thermal_mode, ThresholdMode::Fixed);
        assert_eq!(part.uv, UvPreprocessConfig::default());
        assert!(toml::from_str::<FusionConfig>("occlusion = 1\n").is_err());
    }
}

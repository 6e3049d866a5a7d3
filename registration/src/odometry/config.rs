//! The `[odometry]` section of `spectramap.toml`: one struct per concern (downsampling, local
//! map, correspondence threshold, loss, stopping rule, tracking-quality gates), each with its
//! documented defaults.

use serde::{Deserialize, Serialize};

use super::error::{OdometryError, Result};

/// Everything the odometry needs, as the `[odometry]` table of `spectramap.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// Input downsampling (KISS-ICP's double voxel grid).
    pub preprocess: PreprocessConfig,
    /// The local map of recent points.
    pub local_map: LocalMapConfig,
    /// The adaptive correspondence threshold.
    pub threshold: ThresholdConfig,
    /// Residual weights and robust kernels.
    pub loss: LossParams,
    /// When Gauss-Newton stops.
    pub convergence: ConvergenceCriteria,
    /// When a registration counts as good, and what happens when it does not.
    pub tracking: TrackingConfig,
    /// The direct photometric term against the previous frame's image.
    pub direct: DirectConfig,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        OdometryConfig {
            preprocess: PreprocessConfig::default(),
            local_map: LocalMapConfig::default(),
            threshold: ThresholdConfig::default(),
            loss: LossParams::default(),
            convergence: ConvergenceCriteria::default(),
            tracking: TrackingConfig::default(),
            direct: DirectConfig::default(),
        }
    }
}

/// Input downsampling of one fused cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessConfig {
    /// Closest depth used, metres (default 0.2).
    pub min_range_m: f64,
    /// Farthest depth used, metres (default 4.0; Kinect-class depth is noisy beyond).
    pub max_range_m: f64,
    /// Pixel stride of the organised cloud before voxelising (default 2: one pixel in four).
    pub pixel_stride: usize,
    /// Voxel of the points added to the map, as a fraction of the map voxel (default 0.5, KISS-ICP).
    pub map_voxel_factor: f64,
    /// Voxel of the points registered, as a multiple of the map voxel (default 1.5, KISS-ICP).
    pub register_voxel_factor: f64,
    /// Voxel of the coarse registration stage, as a multiple of the map voxel (default 3.0).
    pub coarse_voxel_factor: f64,
    /// Fine points whose intensity gradient exceeds this, per metre, are registered too, so that
    /// texture edges drive the photometric term (default 3.0; photometric term only).
    pub min_texture_gradient: f64,
    /// Most such texture points per frame (default 2000).
    pub max_texture_points: usize,
    /// Pixel step between the samples of the window a point's plane, intensity and temperature
    /// gradients are fitted over (default 2).
    pub gradient_step_px: usize,
    /// Half-width of the window a plane is fitted over for each point's normal, denoised
    /// position and gradients, pixels; 0 takes the fused cloud's normals and central
    /// differences (default 0: the fitted planes track more precisely on textured walls but
    /// let ICP run away where the geometry is degenerate, see docs/odometry.md).
    pub normal_radius_px: usize,
    /// Largest relative depth jump between neighbours used for normals and gradients (default 0.05).
    pub max_depth_jump: f64,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        PreprocessConfig {
            min_range_m: 0.2,
            max_range_m: 4.0,
            pixel_stride: 2,
            map_voxel_factor: 0.5,
            register_voxel_factor: 1.5,
            coarse_voxel_factor: 3.0,
            min_texture_gradient: 3.0,
            max_texture_points: 2000,
            gradient_step_px: 2,
            normal_radius_px: 0,
            max_depth_jump: 0.05,
        }
    }
}

/// The local map: a voxel hash of recent points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalMapConfig {
    /// Edge of a map voxel, metres (default 0.04).
    pub voxel_size_m: f64,
    /// Most points kept per voxel (default 8).
    pub max_points_per_voxel: usize,
    /// Voxels farther than this from the rig are dropped, metres (default 5.0).
    pub max_distance_m: f64,
    /// Voxels not refreshed for this many integrated frames are dropped (default 300).
    pub max_age_frames: u64,
    /// Most voxels kept; the oldest go first beyond it (default 200000).
    pub max_voxels: usize,
    /// A new point within the spacing of a map point moves that point along its normal toward
    /// the mean of its observations, up to this many (later ones weigh 1/this); 0 or 1 keeps map
    /// points as first seen, as KISS-ICP does (default 0).
    pub max_point_observations: u32,
}

impl Default for LocalMapConfig {
    fn default() -> Self {
        LocalMapConfig {
            voxel_size_m: 0.04,
            max_points_per_voxel: 8,
            max_distance_m: 5.0,
            max_age_frames: 300,
            max_voxels: 200_000,
            max_point_observations: 0,
        }
    }
}

/// KISS-ICP's adaptive threshold: the correspondence distance follows the recent deviation of
/// the motion from the constant-velocity prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThresholdConfig {
    /// Correspondence distance before any motion is seen and after a tracking loss, metres (default 0.15).
    pub initial_m: f64,
    /// Smallest correspondence distance, metres (default 0.02: above Kinect-class depth noise).
    pub min_m: f64,
    /// Largest correspondence distance, metres (default 0.3).
    pub max_m: f64,
    /// Prediction errors below this are not counted as motion, metres (default 0.002).
    pub min_motion_m: f64,
    /// Range used to turn a rotation error into a displacement, metres (default 3.0).
    pub range_m: f64,
}

impl Default for ThresholdConfig {
    fn default() -> Self {
        ThresholdConfig { initial_m: 0.15, min_m: 0.02, max_m: 0.3, min_motion_m: 0.002, range_m: 3.0 }
    }
}

/// The robust kernel of a residual.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// Geman-McClure: w = (k² / (k² + r²))².
    GemanMcClure,
    /// Tukey's biweight: w = (1 - (r/k)²)² inside k, 0 outside.
    Tukey,
}

/// Loss parameters: which residuals, how they are weighted, and their robust kernels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossParams {
    /// Kernel of the point-to-plane residual (default Geman-McClure).
    pub geometric_kernel: KernelKind,
    /// Kernel of the photometric and thermal residuals (default Geman-McClure).
    pub photometric_kernel: KernelKind,
    /// Geometric kernel scale as a fraction of the correspondence threshold (default 1/3, KISS-ICP).
    pub geometric_kernel_fraction: f64,
    /// Smallest geometric kernel scale, metres (default 0.005).
    pub min_geometric_kernel_m: f64,
    /// Point-to-plane against the mean of the map point's and the frame point's normals
    /// (symmetric ICP, Rusinkiewicz 2019) instead of the map point's alone (default true: toilet
    /// 300 frames ATE 4.30 -> 3.60 mm, 7-Scenes 2.81 -> 2.71 cm, see docs/odometry.md).
    pub symmetric_point_to_plane: bool,
    /// Whiten each point-to-plane pair by its depth noise, which grows with z² (structured light
    /// and stereo): by `z_med² · sqrt(2 / (z_f⁴ + z_m⁴))`, `z_f` and `z_m` the depths the frame and
    /// map points were seen at and `z_med` the frame's median depth (default true: 7-Scenes ATE
    /// 2.71 -> 2.36 cm, TUM keyframes 1.03 -> 0.14 m, toilet 3.15 -> 2.79 mm, ward 4.50 -> 3.21 mm,
    /// see docs/odometry.md).
    pub depth_noise_weighting: bool,
    /// Weight of the photometric residual relative to the point-to-plane one, in metres per
    /// unit intensity (default 0.05; 0 switches the photometric term off, e.g. for depth-only data).
    pub photometric_weight: f64,
    /// Photometric kernel scale, intensity units in [0, 1] (default 0.3: tile edges are steps of that size).
    pub photometric_kernel_scale: f64,
    /// Weight of the thermal residual, metres per kelvin (default 0: off).
    pub thermal_weight: f64,
    /// Thermal kernel scale, kelvin (default 1.0).
    pub thermal_kernel_k: f64,
    /// Information of the constant-velocity prior on translation, 1/m² (default 1.0: about one
    /// residual's worth, so it only holds directions nothing else constrains).
    pub prior_translation_weight: f64,
    /// Information of the constant-velocity prior on rotation, 1/rad² (default 1.0).
    pub prior_rotation_weight: f64,
}

impl Default for LossParams {
    fn default() -> Self {
        LossParams {
            geometric_kernel: KernelKind::GemanMcClure,
            photometric_kernel: KernelKind::GemanMcClure,
            geometric_kernel_fraction: 1.0 / 3.0,
            min_geometric_kernel_m: 0.005,
            symmetric_point_to_plane: true,
            depth_noise_weighting: true,
            photometric_weight: 0.05,
            photometric_kernel_scale: 0.3,
            thermal_weight: 0.0,
            thermal_kernel_k: 1.0,
            prior_translation_weight: 1.0,
            prior_rotation_weight: 1.0,
        }
    }
}

/// The stopping rule of Gauss-Newton (per coarse-to-fine stage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConvergenceCriteria {
    /// Most iterations of the coarse stage (default 8; 0 skips the coarse stage).
    pub coarse_iterations: usize,
    /// Most iterations of the fine stage (default 15).
    pub fine_iterations: usize,
    /// Stop when the update is below this, metres + radians (default 2e-4).
    pub min_update: f64,
}

impl Default for ConvergenceCriteria {
    fn default() -> Self {
        ConvergenceCriteria { coarse_iterations: 8, fine_iterations: 15, min_update: 2e-4 }
    }
}

/// Quality gates of a registration and the tracking-loss policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackingConfig {
    /// Fewest registration points for a frame to be tracked (default 100).
    pub min_points: usize,
    /// Least fraction of registration points with a correspondence for a good frame (default 0.5).
    pub min_fitness: f64,
    /// Largest inlier point-to-plane RMSE of a good frame, metres (default 0.03).
    pub max_inlier_rmse_m: f64,
    /// An eigenvalue of the scaled geometric Hessian below this fraction of the largest marks a
    /// degenerate direction (default 0.02).
    pub degeneracy_ratio: f64,
    /// A frame whose pose's standard deviation along its least constrained direction
    /// (`IcpResult::weakest_std_m`) exceeds this is reported unobservable (`IcpResult::unobservable`):
    /// the data cannot place it, as in front of a featureless flat wall, metres; 0 turns the
    /// report off (default 0.003).
    pub max_pose_std_m: f64,
    /// After this many failed frames in a row the local map is dropped and the next usable frame
    /// starts a new one where the rig is believed to be, so that tracking resumes after a long
    /// loss (the camera has moved on and no longer sees the old map there); 0 never drops it
    /// (default 15: half a second at 30 Hz).
    pub max_lost_frames: usize,
    /// Fastest believable motion of the rig since its last trusted pose, metres per second; a
    /// registration implying more is not trusted (a hand-held rig walks at about 1.2 m/s; default
    /// 3; 0 turns the check off).
    pub max_speed_mps: f64,
    /// Fastest believable turn of the rig since its last trusted pose, degrees per second
    /// (a quick look round is about 135 deg/s; default 360; 0 turns the check off).
    pub max_turn_deg_s: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        TrackingConfig {
            min_points: 100,
            min_fitness: 0.5,
            max_inlier_rmse_m: 0.03,
            degeneracy_ratio: 0.02,
            max_pose_std_m: 0.003,
            max_lost_frames: 15,
            max_speed_mps: 3.0,
            max_turn_deg_s: 360.0,
        }
    }
}

/// The direct photometric term (Kerl et al. 2013): textured pixels of the frame compared with
/// the previous frame's grey image where the pose moves them, coarse to fine. Needs the RGB
/// camera (`Odometry::with_camera`); without it the term is off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DirectConfig {
    /// Metres of point-to-plane residual that one unit of intensity (0-1) is worth; 0 turns the
    /// term off (default 0.1: it holds the simulated toilet walk's flat door-and-wall stretch,
    /// 300 frames ATE 4.2 mm against 432 mm without it, see docs/odometry.md).
    pub weight: f64,
    /// Geman-McClure scale of the intensity residual, intensity units (default 0.05).
    pub kernel_scale: f64,
    /// Most textured pixels used per frame (default 3000).
    pub max_points: usize,
    /// Smallest intensity gradient of a used pixel, per half-resolution pixel (default 0.01).
    pub min_gradient: f64,
    /// Pyramid levels, coarse to fine, 1-3 (default 3).
    pub levels: usize,
    /// Pixels with a depth jump (occlusion boundary) within this many pixels are not used, pixels;
    /// 0 keeps them (default 4).
    pub edge_margin_px: usize,
    /// Relative depth difference between a pixel and its neighbour `edge_margin_px` away that
    /// counts as a jump (default 0.05).
    pub max_depth_jump: f64,
}

impl Default for DirectConfig {
    fn default() -> Self {
        DirectConfig {
            weight: 0.1,
            kernel_scale: 0.05,
            max_points: 3000,
            min_gradient: 0.01,
            levels: 3,
            edge_margin_px: 4,
            max_depth_jump: 0.05,
        }
    }
}

impl OdometryConfig {
    /// Checks the values make sense; errors name the `odometry.*` field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(OdometryError::config(name, format!("must be a positive number, got {v}")))
            }
        };
        let nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(OdometryError::config(name, format!("must be a non-negative number, got {v}")))
            }
        };
        let p = &self.preprocess;
        pos("odometry.preprocess.min_range_m", p.min_range_m)?;
        pos("odometry.preprocess.max_range_m", p.max_range_m)?;
        if p.max_range_m <= p.min_range_m {
            return Err(OdometryError::config(
                "odometry.preprocess.max_range_m",
                format!("{} must exceed min_range_m {}", p.max_range_m, p.min_range_m),
            ));
        }
        if p.pixel_stride == 0 || p.gradient_step_px == 0 {
            return Err(OdometryError::config("odometry.preprocess.pixel_stride", "pixel_stride and gradient_step_px must be at least 1"));
        }
        if p.normal_radius_px > 32 {
            return Err(OdometryError::config(
                "odometry.preprocess.normal_radius_px",
                format!("must be 0..=32, got {}", p.normal_radius_px),
            ));
        }
        pos("odometry.preprocess.map_voxel_factor", p.map_voxel_factor)?;
        pos("odometry.preprocess.register_voxel_factor", p.register_voxel_factor)?;
        pos("odometry.preprocess.coarse_voxel_factor", p.coarse_voxel_factor)?;
        pos("odometry.preprocess.max_depth_jump", p.max_depth_jump)?;
        let m = &self.local_map;
        pos("odometry.local_map.voxel_size_m", m.voxel_size_m)?;
        pos("odometry.local_map.max_distance_m", m.max_distance_m)?;
        if m.max_points_per_voxel == 0 || m.max_voxels == 0 || m.max_age_frames == 0 {
            return Err(OdometryError::config(
                "odometry.local_map.max_points_per_voxel",
                "max_points_per_voxel, max_voxels and max_age_frames must be at least 1",
            ));
        }
        let t = &self.threshold;
        pos("odometry.threshold.initial_m", t.initial_m)?;
        pos("odometry.threshold.min_m", t.min_m)?;
        pos("odometry.threshold.max_m", t.max_m)?;
        pos("odometry.threshold.range_m", t.range_m)?;
        nonneg("odometry.threshold.min_motion_m", t.min_motion_m)?;
        if t.max_m < t.min_m {
            return Err(OdometryError::config("odometry.threshold.max_m", format!("{} is below min_m {}", t.max_m, t.min_m)));
        }
        let l = &self.loss;
        pos("odometry.loss.geometric_kernel_fraction", l.geometric_kernel_fraction)?;
        pos("odometry.loss.min_geometric_kernel_m", l.min_geometric_kernel_m)?;
        nonneg("odometry.loss.photometric_weight", l.photometric_weight)?;
        pos("odometry.loss.photometric_kernel_scale", l.photometric_kernel_scale)?;
        nonneg("odometry.loss.thermal_weight", l.thermal_weight)?;
        pos("odometry.loss.thermal_kernel_k", l.thermal_kernel_k)?;
        nonneg("odometry.loss.prior_translation_weight", l.prior_translation_weight)?;
        nonneg("odometry.loss.prior_rotation_weight", l.prior_rotation_weight)?;
        let d = &self.direct;
        nonneg("odometry.direct.weight", d.weight)?;
        pos("odometry.direct.kernel_scale", d.kernel_scale)?;
        nonneg("odometry.direct.min_gradient", d.min_gradient)?;
        pos("odometry.direct.max_depth_jump", d.max_depth_jump)?;
        if d.edge_margin_px > 32 {
            return Err(OdometryError::config("odometry.direct.edge_margin_px", format!("must be 0..=32, got {}", d.edge_margin_px)));
        }
        if !(1..=3).contains(&d.levels) {
            return Err(OdometryError::config("odometry.direct.levels", format!("must be 1..=3, got {}", d.levels)));
        }
        pos("odometry.convergence.min_update", self.convergence.min_update)?;
        if self.convergence.fine_iterations == 0 {
            return Err(OdometryError::config("odometry.convergence.fine_iterations", "must be at least 1"));
        }
        let k = &self.tracking;
        if !(0.0..=1.0).contains(&k.min_fitness) {
            return Err(OdometryError::config("odometry.tracking.min_fitness", format!("must be in [0, 1], got {}", k.min_fitness)));
        }
        pos("odometry.tracking.max_inlier_rmse_m", k.max_inlier_rmse_m)?;
        pos("odometry.tracking.degeneracy_ratio", k.degeneracy_ratio)?;
        nonneg("odometry.tracking.max_pose_std_m", k.max_pose_std_m)?;
        nonneg("odometry.tracking.max_speed_mps", k.max_speed_mps)?;
        nonneg("odometry.tracking.max_turn_deg_s", k.max_turn_deg_s)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_name_the_field() {
        OdometryConfig::default().validate().expect("defaults are valid");
        let mut c = OdometryConfig::default();
        c.local_map.voxel_size_m = -1.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("odometry.local_map.voxel_size_m"), "{e}");
    }
}

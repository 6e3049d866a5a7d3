//! What the odometry returns: the registration with its quality measures, and the per-frame
//! tracking result with the tracking state.

use nalgebra::Isometry3;
use sensors::Stamp;

use super::degeneracy::DegenerateDirection;

/// One frame-to-map registration and its quality.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// The estimated pose, mapping local-map (world) points into the RGB frame.
    pub rgb_from_map: Isometry3<f64>,
    /// Fraction of registered points with a correspondence within the threshold, in [0, 1].
    pub fitness: f64,
    /// RMS point-to-plane distance of the correspondences, metres.
    pub inlier_rmse: f64,
    /// Gauss-Newton iterations over all coarse-to-fine stages.
    pub iterations: usize,
    /// Directions the geometry left weakly constrained (empty when well conditioned).
    pub degenerate_directions: Vec<DegenerateDirection>,
    /// Correspondence threshold used by the fine stage, metres.
    pub threshold_m: f64,
    /// Points registered in the fine stage.
    pub points: usize,
    /// Standard deviation of the pose along its least constrained direction given every term
    /// (inlier RMSE over the square root of the cost's smallest curvature; rotations as metres of
    /// arc at half the threshold range), metres: the absolute degeneracy measure.
    pub weakest_std_m: f64,
    /// Whether `weakest_std_m` exceeds `[odometry.tracking] max_pose_std_m`: the data cannot place
    /// the pose (it may slide), though the frame is still integrated.
    pub unobservable: bool,
}

/// Why a frame was or was not used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameQuality {
    /// The first frame with depth: it starts the map at the start pose.
    First,
    /// Registered well and integrated.
    Good,
    /// Too few points with depth to register (e.g. an empty depth frame).
    TooFewPoints {
        /// Registration points the frame had.
        points: usize,
    },
    /// Too few registered points found a correspondence.
    PoorFitness {
        /// The fitness reached.
        fitness: f64,
    },
    /// The correspondences are too far from their planes.
    HighRmse {
        /// The inlier RMSE reached, metres.
        inlier_rmse: f64,
    },
    /// The registration ended too far from the prediction (or not at a finite pose) for a
    /// hand-held rig between two frames.
    Diverged {
        /// Distance from the predicted position, metres (infinite when the pose is not finite).
        moved_m: f64,
    },
    /// The registration implies a motion since the last trusted pose faster than a hand-held rig
    /// moves (`[odometry.tracking] max_speed_mps`, `max_turn_deg_s`): the map has slid.
    ImplausibleMotion {
        /// Speed since the last trusted pose, metres per second.
        speed_mps: f64,
        /// Turn rate since the last trusted pose, degrees per second.
        turn_deg_s: f64,
    },
}

impl FrameQuality {
    /// Whether the frame's pose is trusted (first or good).
    pub fn is_good(self) -> bool {
        matches!(self, FrameQuality::First | FrameQuality::Good)
    }
}

/// Tracking state after a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingState {
    /// No frame with depth seen yet.
    Initializing,
    /// The last frame registered well.
    Tracking,
    /// Registration has failed since the frame stamped `since`; the pose is coasting on the
    /// constant-velocity model until a good frame re-acquires the map.
    Lost {
        /// Stamp of the first failed frame.
        since: Stamp,
    },
}

/// A stretch of frames during which tracking was lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackingLoss {
    /// Stamp of the first failed frame.
    pub start: Stamp,
    /// Stamp of the last failed frame.
    pub last_failed: Stamp,
    /// Stamp of the good frame that re-acquired tracking (`None` while still lost).
    pub recovered: Option<Stamp>,
    /// Number of failed frames.
    pub frames: usize,
    /// Whether the loss lasted long enough that the local map was dropped and tracking
    /// restarted from a new one (the poses before and after are then not tied together).
    pub map_reset: bool,
}

/// The odometry's answer for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackResult {
    /// Stamp of the RGB-D frame.
    pub stamp: Stamp,
    /// Pose of the RGB camera in the world (the registered one, or the prediction when lost).
    pub world_from_rgb: Isometry3<f64>,
    /// The registration, when one was run.
    pub icp: Option<IcpResult>,
    /// How the frame was judged.
    pub quality: FrameQuality,
    /// Whether the frame's points are added to the local map (before the next frame is registered).
    pub integrated: bool,
    /// Tracking state after this frame.
    pub state: TrackingState,
    /// Wall-clock time spent on this frame, seconds.
    pub seconds: f64,
}

//! The mapping pipeline: each RGB-D frame is fused with its thermal and UV frames, tracked
//! against the local map, and integrated into the multispectral voxel map.
//!
//! The three stages are separate types so that [`crate::overlap`] can run them in threads of
//! their own (fusion of frame k+1 and integration of frame k-1 while frame k is tracked), and
//! [`Pipeline::process`] runs them one after another. Both give the same bits, because the only
//! thing that flows backwards, the motion model that fusion uses to compensate the thermal/UV
//! skew, is defined with a fixed lag: frame k is fused with the trusted poses known after frame
//! k-2 was tracked ([`MotionQueue`]), whichever way the stages are scheduled.

use std::collections::VecDeque;
use std::time::Instant;

use nalgebra::Isometry3;
use registration::fusion::{Fuser, FusionStats, MotionCompensation};
use registration::odometry::{Odometry, TrackResult};
use registration::FusedCloud;
use sensors::{Rig, Stamp, SyncedFrame, Trajectory};

use crate::config::SpectramapConfig;
use crate::motion::skew_motion;

/// Frames between the tracked frame whose poses the motion model holds and the frame fused with
/// it: fusion may run one frame ahead of tracking.
pub const MOTION_LAG_FRAMES: usize = 2;

/// Wall-clock seconds spent in each stage, summed over frames.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Cross-spectral alignment and fusion.
    pub fuse_s: f64,
    /// ICP odometry.
    pub track_s: f64,
    /// Voxel map integration.
    pub integrate_s: f64,
}

/// What happened to one frame.
#[derive(Debug, Clone)]
pub struct FrameOutcome {
    /// 0-based RGB-D frame index.
    pub index: usize,
    /// What fusion did.
    pub fusion: FusionStats,
    /// What tracking did.
    pub track: TrackResult,
    /// Whether the frame was handed to the voxel map (tracking trusted).
    pub integrated: bool,
}

/// One trusted pose: its stamp and `world_from_rgb`.
type StampedPose = (Stamp, Isometry3<f64>);

/// The last two trusted poses, oldest first: the constant-velocity model of the rig's motion.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotionModel {
    poses: [Option<StampedPose>; 2],
}

impl MotionModel {
    /// The model after one more trusted pose.
    pub fn with(self, stamp: Stamp, world_from_rgb: Isometry3<f64>) -> Self {
        MotionModel { poses: [self.poses[1], Some((stamp, world_from_rgb))] }
    }

    /// The two poses, when both are known.
    fn pair(&self) -> Option<(StampedPose, StampedPose)> {
        Some((self.poses[0]?, self.poses[1]?))
    }
}

/// The motion models on their way from tracking back to fusion, [`MOTION_LAG_FRAMES`] deep:
/// frame k takes the model published after frame k-2 (an empty one for frames 0 and 1).
#[derive(Debug, Clone)]
pub struct MotionQueue {
    queue: VecDeque<MotionModel>,
}

impl Default for MotionQueue {
    fn default() -> Self {
        MotionQueue { queue: std::iter::repeat_n(MotionModel::default(), MOTION_LAG_FRAMES).collect() }
    }
}

impl MotionQueue {
    /// The model for the next frame to fuse, if it has been published.
    pub fn take(&mut self) -> Option<MotionModel> {
        self.queue.pop_front()
    }

    /// Publishes the model after the next frame in order was tracked (or skipped).
    pub fn publish(&mut self, model: MotionModel) {
        self.queue.push_back(model);
    }
}

/// Stage 1: cross-spectral alignment and fusion of one synchronised frame.
pub struct FuseStage {
    fuser: Fuser,
    motion_compensation: bool,
}

impl FuseStage {
    /// The fusion stage for `rig` with `config`.
    pub fn new(rig: &Rig, config: &SpectramapConfig) -> anyhow::Result<Self> {
        Ok(FuseStage { fuser: Fuser::new(rig, &config.fusion)?, motion_compensation: config.pipeline.motion_compensation })
    }

    /// Fuses `frame` into `cloud` (eqs. 1-7), moving points across the thermal/UV skew with `motion`.
    pub fn fuse(&mut self, frame: &SyncedFrame, motion: &MotionModel, cloud: &mut FusedCloud) -> anyhow::Result<FusionStats> {
        let compensation = self.skew_compensation(frame, motion);
        Ok(self.fuser.fuse(frame.into(), compensation.as_ref(), cloud)?)
    }

    /// The rig's motion across this frame's thermal and UV skews, from the model's two poses
    /// (None before two are known, or when compensation is off).
    fn skew_compensation(&self, frame: &SyncedFrame, motion: &MotionModel) -> Option<MotionCompensation> {
        if !self.motion_compensation {
            return None;
        }
        let ((s0, p0), (s1, p1)) = motion.pair()?;
        let dt = s1.secs_since(s0);
        let stamp = frame.rgbd.stamp();
        Some(MotionCompensation {
            rgb_at_thermal_from_rgb: frame.thermal.as_ref().and_then(|t| skew_motion(&p0, &p1, dt, t.stamp.secs_since(stamp))),
            rgb_at_uv_from_rgb: frame.uv.as_ref().and_then(|u| skew_motion(&p0, &p1, dt, u.stamp.secs_since(stamp))),
        })
    }
}

/// Stage 2: frame-to-map ICP odometry, the trajectory, and the motion model it publishes.
pub struct TrackStage {
    odometry: Odometry,
    trajectory: Trajectory,
    model: MotionModel,
}

impl TrackStage {
    /// The tracking stage for `rig` (the direct term uses its RGB camera) with `config`.
    pub fn new(rig: &Rig, config: &SpectramapConfig) -> anyhow::Result<Self> {
        Ok(TrackStage {
            odometry: Odometry::new(config.odometry.clone())?.with_camera(rig.rgb.camera.clone()),
            trajectory: Trajectory::default(),
            model: MotionModel::default(),
        })
    }

    /// Tracks a fused cloud; records its pose, and returns the result with the motion model to
    /// publish (updated when tracking is trusted).
    pub fn track(&mut self, cloud: &FusedCloud) -> (TrackResult, MotionModel) {
        let track = self.odometry.track(cloud);
        if track.quality.is_good() {
            self.model = self.model.with(track.stamp, track.world_from_rgb);
        }
        self.trajectory.push(track.stamp, track.world_from_rgb);
        (track, self.model)
    }

    /// The motion model to publish for a frame that could not be fused (unchanged).
    pub fn model(&self) -> MotionModel {
        self.model
    }

    /// The odometry (its tracking losses).
    pub fn odometry(&self) -> &Odometry {
        &self.odometry
    }

    /// The trajectory so far (world_from_rgb per tracked RGB-D frame).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// Consumes the stage, returning the trajectory.
    pub fn into_trajectory(self) -> Trajectory {
        self.trajectory
    }
}

/// Stage 3: integration of trusted frames into the multispectral voxel map.
pub struct IntegrateStage {
    integrator: maps::Integrator,
    map: maps::VoxelMap,
    integrated: usize,
}

impl IntegrateStage {
    /// An empty map with `config`'s map section.
    pub fn new(config: &SpectramapConfig) -> anyhow::Result<Self> {
        Ok(IntegrateStage { integrator: maps::Integrator::new(), map: maps::VoxelMap::new(config.map.clone())?, integrated: 0 })
    }

    /// Integrates `cloud` at `world_from_rgb`.
    pub fn integrate(&mut self, cloud: &FusedCloud, world_from_rgb: &Isometry3<f64>) -> anyhow::Result<()> {
        self.integrator.integrate(&mut self.map, cloud, world_from_rgb)?;
        self.integrated += 1;
        Ok(())
    }

    /// Frames integrated so far.
    pub fn integrated(&self) -> usize {
        self.integrated
    }

    /// The voxel map built so far.
    pub fn map(&self) -> &maps::VoxelMap {
        &self.map
    }

    /// Consumes the stage, returning the map.
    pub fn into_map(self) -> maps::VoxelMap {
        self.map
    }
}

/// The three stages run one after another, frame by frame.
pub struct Pipeline {
    fuse: FuseStage,
    track: TrackStage,
    integrate: IntegrateStage,
    motion: MotionQueue,
    cloud: FusedCloud,
    times: StageTimes,
    frames: usize,
}

impl Pipeline {
    /// A pipeline for `rig` with `config` (validated by its stages).
    pub fn new(rig: &Rig, config: &SpectramapConfig) -> anyhow::Result<Self> {
        Ok(Pipeline {
            fuse: FuseStage::new(rig, config)?,
            track: TrackStage::new(rig, config)?,
            integrate: IntegrateStage::new(config)?,
            motion: MotionQueue::default(),
            cloud: FusedCloud::default(),
            times: StageTimes::default(),
            frames: 0,
        })
    }

    /// Processes one synchronised frame: fuse, track, integrate.
    pub fn process(&mut self, frame: &SyncedFrame) -> anyhow::Result<FrameOutcome> {
        // 1. Fuse: align thermal and UV into the RGB-D frame (eqs. 1-7), moving points across
        //    the thermal/UV skew with the constant-velocity motion of the trusted poses.
        let t0 = Instant::now();
        self.frames += 1;
        let motion = self.motion.take().unwrap_or_default();
        let fusion = match self.fuse.fuse(frame, &motion, &mut self.cloud) {
            Ok(f) => f,
            Err(e) => {
                self.motion.publish(self.track.model());
                return Err(e);
            }
        };
        // 2. Track the fused cloud against the local map (frame-to-map ICP).
        let t1 = Instant::now();
        let (track, model) = self.track.track(&self.cloud);
        self.motion.publish(model);
        // 3. Integrate into the voxel map at the tracked pose, only when tracking is trusted.
        let t2 = Instant::now();
        let integrated = track.quality.is_good();
        let result = if integrated { self.integrate.integrate(&self.cloud, &track.world_from_rgb) } else { Ok(()) };
        let t3 = Instant::now();
        self.times.fuse_s += (t1 - t0).as_secs_f64();
        self.times.track_s += (t2 - t1).as_secs_f64();
        self.times.integrate_s += (t3 - t2).as_secs_f64();
        result?;
        Ok(FrameOutcome { index: frame.index, fusion, track, integrated })
    }

    /// The voxel map built so far.
    pub fn map(&self) -> &maps::VoxelMap {
        self.integrate.map()
    }

    /// The trajectory so far (world_from_rgb per RGB-D frame).
    pub fn trajectory(&self) -> &Trajectory {
        self.track.trajectory()
    }

    /// The odometry (its tracking losses).
    pub fn odometry(&self) -> &Odometry {
        self.track.odometry()
    }

    /// Time spent per stage so far.
    pub fn times(&self) -> StageTimes {
        self.times
    }

    /// Frames that reached the pipeline and frames integrated into the map.
    pub fn counts(&self) -> (usize, usize) {
        (self.frames, self.integrate.integrated())
    }

    /// The last fused cloud (for exports of one view).
    pub fn last_cloud(&self) -> &FusedCloud {
        &self.cloud
    }

    /// Consumes the pipeline, returning the map and the trajectory.
    pub fn finish(self) -> (maps::VoxelMap, Trajectory) {
        (self.integrate.into_map(), self.track.into_trajectory())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_k_is_fused_with_the_model_published_after_frame_k_minus_2() {
        let mut q = MotionQueue::default();
        let pose = |x: f64| MotionModel::default().with(Stamp(x as i64), Isometry3::translation(x, 0.0, 0.0));
        // Frames 0 and 1 are fused before anything was tracked.
        assert_eq!(q.take(), Some(MotionModel::default()));
        q.publish(pose(0.0));
        assert_eq!(q.take(), Some(MotionModel::default()));
        q.publish(pose(1.0));
        assert_eq!(q.take(), Some(pose(0.0)));
        // Frame 3 takes frame 1's model; nothing is left until frame 2 has been tracked.
        assert_eq!(q.take(), Some(pose(1.0)));
        assert_eq!(q.take(), None);
    }

    #[test]
    fn the_model_keeps_the_last_two_poses() {
        let m = MotionModel::default();
        assert!(m.pair().is_none());
        let m = m.with(Stamp(1), Isometry3::identity());
        assert!(m.pair().is_none());
        let m = m.with(Stamp(2), Isometry3::translation(1.0, 0.0, 0.0)).with(Stamp(3), Isometry3::translation(2.0, 0.0, 0.0));
        let ((s0, _), (s1, p1)) = m.pair().expect("two poses");
        assert_eq!((s0, s1), (Stamp(2), Stamp(3)));
        assert_eq!(p1.translation.x, 2.0);
    }
}

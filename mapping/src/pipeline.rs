//! The mapping pipeline: each RGB-D frame is fused with its thermal and UV frames, tracked
//! against the local map, and integrated into the multispectral voxel map.

use std::time::Instant;

use nalgebra::Isometry3;
use registration::fusion::{Fuser, FusionStats, MotionCompensation};
use registration::odometry::{Odometry, TrackResult};
use registration::FusedCloud;
use sensors::{Rig, SyncedFrame, Trajectory};

use crate::config::SpectramapConfig;
use crate::motion::skew_motion;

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
    /// Whether the frame went into the voxel map.
    pub integrated: bool,
}

/// The pipeline's state: fuser, odometry, voxel map and the trajectory so far.
pub struct Pipeline {
    fuser: Fuser,
    odometry: Odometry,
    integrator: maps::Integrator,
    map: maps::VoxelMap,
    cloud: FusedCloud,
    trajectory: Trajectory,
    /// Poses of frames whose tracking was trusted, for the motion model (newest last).
    trusted: Vec<(sensors::Stamp, Isometry3<f64>)>,
    motion_compensation: bool,
    times: StageTimes,
    frames: usize,
    integrated: usize,
}

impl Pipeline {
    /// A pipeline for `rig` with `config` (validated by its stages).
    pub fn new(rig: &Rig, config: &SpectramapConfig) -> anyhow::Result<Self> {
        Ok(Pipeline {
            fuser: Fuser::new(rig, &config.fusion)?,
            odometry: Odometry::new(config.odometry.clone())?.with_camera(rig.rgb.camera.clone()),
            integrator: maps::Integrator::new(),
            map: maps::VoxelMap::new(config.map.clone())?,
            cloud: FusedCloud::default(),
            trajectory: Trajectory::default(),
            trusted: Vec::with_capacity(3),
            motion_compensation: config.pipeline.motion_compensation,
            times: StageTimes::default(),
            frames: 0,
            integrated: 0,
        })
    }

    /// Processes one synchronised frame: fuse, track, integrate.
    pub fn process(&mut self, frame: &SyncedFrame) -> anyhow::Result<FrameOutcome> {
        // 1. Fuse: align thermal and UV into the RGB-D frame (eqs. 1-7), moving points across
        //    the thermal/UV skew with the constant-velocity motion of the trusted poses.
        let t0 = Instant::now();
        let motion = self.skew_compensation(frame);
        let fusion = self.fuser.fuse(frame.into(), motion.as_ref(), &mut self.cloud)?;
        // 2. Track the fused cloud against the local map (frame-to-map ICP).
        let t1 = Instant::now();
        let track = self.odometry.track(&self.cloud);
        // 3. Integrate into the voxel map at the tracked pose, only when tracking is trusted.
        let t2 = Instant::now();
        let integrated = track.quality.is_good();
        if integrated {
            self.integrator.integrate(&mut self.map, &self.cloud, &track.world_from_rgb)?;
            self.trusted.push((track.stamp, track.world_from_rgb));
            if self.trusted.len() > 2 {
                self.trusted.remove(0);
            }
            self.integrated += 1;
        }
        // 4. Record the trajectory and the time per stage.
        let t3 = Instant::now();
        self.trajectory.push(track.stamp, track.world_from_rgb);
        self.times.fuse_s += (t1 - t0).as_secs_f64();
        self.times.track_s += (t2 - t1).as_secs_f64();
        self.times.integrate_s += (t3 - t2).as_secs_f64();
        self.frames += 1;
        Ok(FrameOutcome { index: frame.index, fusion, track, integrated })
    }

    /// The rig's motion across this frame's thermal and UV skews, predicted from the last two
    /// trusted poses (None before two, or when compensation is off).
    fn skew_compensation(&self, frame: &SyncedFrame) -> Option<MotionCompensation> {
        if !self.motion_compensation {
            return None;
        }
        let [(s0, p0), (s1, p1)] = self.trusted.as_slice() else { return None };
        let dt = s1.secs_since(*s0);
        let stamp = frame.rgbd.stamp();
        Some(MotionCompensation {
            rgb_at_thermal_from_rgb: frame.thermal.as_ref().and_then(|t| skew_motion(p0, p1, dt, t.stamp.secs_since(stamp))),
            rgb_at_uv_from_rgb: frame.uv.as_ref().and_then(|u| skew_motion(p0, p1, dt, u.stamp.secs_since(stamp))),
        })
    }

    /// The voxel map built so far.
    pub fn map(&self) -> &maps::VoxelMap {
        &self.map
    }

    /// Mutable access to the map (to fill in its header before saving).
    pub fn map_mut(&mut self) -> &mut maps::VoxelMap {
        &mut self.map
    }

    /// The trajectory so far (world_from_rgb per RGB-D frame).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The odometry (its tracking losses).
    pub fn odometry(&self) -> &Odometry {
        &self.odometry
    }

    /// Time spent per stage so far.
    pub fn times(&self) -> StageTimes {
        self.times
    }

    /// Frames processed and frames integrated into the map.
    pub fn counts(&self) -> (usize, usize) {
        (self.frames, self.integrated)
    }

    /// The last fused cloud (for exports of one view).
    pub fn last_cloud(&self) -> &FusedCloud {
        &self.cloud
    }

    /// Consumes the pipeline, returning the map and the trajectory.
    pub fn finish(self) -> (maps::VoxelMap, Trajectory) {
        (self.map, self.trajectory)
    }
}

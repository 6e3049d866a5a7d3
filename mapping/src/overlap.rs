//! Running the pipeline over a stream of frames: either overlapped, each stage in a thread of its
//! own (fusion of frame k+1 and integration of frame k-1 while frame k is tracked), or one stage
//! after another through [`Pipeline::process`]. Both give the same map and trajectory bit for
//! bit: the stages are the same code, each keeps the frames in order, and fusion takes its motion
//! model with the fixed lag of [`crate::pipeline::MotionQueue`] (tested in `tests/`).
//!
//! Memory stays bounded whatever the log length: the channels between the stages hold one frame
//! each and the fused clouds are recycled through a pool of [`CLOUDS`].

use std::sync::mpsc::{channel, sync_channel, Receiver};
use std::time::Instant;

use anyhow::anyhow;
use nalgebra::Isometry3;
use registration::fusion::FusionStats;
use registration::FusedCloud;
use sensors::{Rig, Stamp, SyncedFrame, Trajectory};

use crate::config::SpectramapConfig;
use crate::pipeline::{FuseStage, IntegrateStage, MotionModel, MotionQueue, Pipeline, StageTimes, TrackStage};

/// Fused clouds in flight at most (one being fused, one queued, one being tracked, one queued
/// for integration; the integrating one is returned before a fifth is needed).
pub const CLOUDS: usize = 4;

/// What running the stages over a log produced.
pub struct StagesOutput {
    /// The voxel map.
    pub map: maps::VoxelMap,
    /// world_from_rgb per tracked RGB-D frame.
    pub trajectory: Trajectory,
    /// Wall-clock seconds per stage, summed over frames (the stages overlap, so the sum may
    /// exceed the elapsed time).
    pub times: StageTimes,
    /// Frames that reached the pipeline.
    pub frames: usize,
    /// Frames integrated into the map.
    pub integrated: usize,
    /// Tracking losses: (first failed stamp, recovery stamp if it recovered, failed frames).
    pub losses: Vec<(Stamp, Option<Stamp>, usize)>,
    /// The first frame the pipeline could not use, and why (such frames are skipped).
    pub first_error: Option<String>,
}

/// Keeps the first of the frames' errors, logging it once.
#[derive(Default)]
struct FirstError(Option<String>);

impl FirstError {
    fn note(&mut self, frame: impl std::fmt::Display, e: &anyhow::Error) {
        if self.0.is_none() {
            tracing::warn!("{frame}: {e:#}; such frames are skipped");
            self.0 = Some(format!("{frame}: {e:#}"));
        }
    }
}

/// Runs the three stages one after another over `frames`; `on_frame` is called after each.
pub fn run_sequential(
    rig: &Rig,
    config: &SpectramapConfig,
    frames: Receiver<SyncedFrame>,
    mut on_frame: impl FnMut(),
) -> anyhow::Result<StagesOutput> {
    let mut pipeline = Pipeline::new(rig, config)?;
    let mut first_error = FirstError::default();
    for frame in frames {
        match pipeline.process(&frame) {
            Ok(out) if !out.integrated => {
                tracing::debug!("frame {} at {}: not integrated ({:?})", out.index, out.track.stamp, out.track.quality);
            }
            Ok(_) => {}
            Err(e) => first_error.note(format_args!("frame {} at {}", frame.index, frame.rgbd.stamp()), &e),
        }
        on_frame();
    }
    let (frames, integrated) = pipeline.counts();
    let times = pipeline.times();
    let losses = pipeline.odometry().losses().iter().map(|l| (l.start, l.recovered, l.frames)).collect();
    let (map, trajectory) = pipeline.finish();
    Ok(StagesOutput { map, trajectory, times, frames, integrated, losses, first_error: first_error.0 })
}

/// One fused frame on its way from the fusion thread to tracking.
struct Fused {
    index: usize,
    stamp: Stamp,
    cloud: FusedCloud,
    fusion: anyhow::Result<FusionStats>,
}

/// What the integration thread hands back.
struct Integrated {
    stage: IntegrateStage,
    seconds: f64,
    first_error: FirstError,
}

/// Runs fusion, tracking and integration in threads of their own over `frames`, each stage in
/// frame order; `on_frame` is called (on the calling thread) after each frame is tracked.
pub fn run_overlapped(
    rig: &Rig,
    config: &SpectramapConfig,
    frames: Receiver<SyncedFrame>,
    mut on_frame: impl FnMut(),
) -> anyhow::Result<StagesOutput> {
    let mut fuse = FuseStage::new(rig, config)?;
    let mut track = TrackStage::new(rig, config)?;
    let mut integrate = IntegrateStage::new(config)?;

    let (fused_tx, fused_rx) = sync_channel::<Fused>(1);
    let (model_tx, model_rx) = channel::<MotionModel>();
    let (pool_tx, pool_rx) = channel::<FusedCloud>();
    let (integrate_tx, integrate_rx) = sync_channel::<(FusedCloud, Isometry3<f64>)>(1);
    let integrate_pool = pool_tx.clone();

    std::thread::scope(|s| {
        // Stage 1: fusion, one frame ahead of tracking, with the motion model of frame k-2.
        let fuser = std::thread::Builder::new().name("fuse".into()).spawn_scoped(s, move || {
            let mut motion = MotionQueue::default();
            let mut allocated = 0;
            let mut seconds = 0.0;
            for frame in frames {
                let model = match motion.take() {
                    Some(m) => m,
                    None => match model_rx.recv() {
                        Ok(m) => m,
                        Err(_) => break,
                    },
                };
                let cloud = match pool_rx.try_recv() {
                    Ok(c) => Some(c),
                    Err(_) if allocated < CLOUDS => {
                        allocated += 1;
                        Some(FusedCloud::default())
                    }
                    Err(_) => pool_rx.recv().ok(),
                };
                let Some(mut cloud) = cloud else { break };
                let t0 = Instant::now();
                let fusion = fuse.fuse(&frame, &model, &mut cloud);
                seconds += t0.elapsed().as_secs_f64();
                let msg = Fused { index: frame.index, stamp: frame.rgbd.stamp(), cloud, fusion };
                if fused_tx.send(msg).is_err() {
                    break;
                }
                // Models published meanwhile wait in the channel, in order.
                while let Ok(m) = model_rx.try_recv() {
                    motion.publish(m);
                }
            }
            seconds
        })?;

        // Stage 3: integration of the trusted frames, in order, behind tracking.
        let integrator = std::thread::Builder::new().name("integrate".into()).spawn_scoped(s, move || {
            let mut seconds = 0.0;
            let mut first_error = FirstError::default();
            for (cloud, pose) in integrate_rx {
                let t0 = Instant::now();
                if let Err(e) = integrate.integrate(&cloud, &pose) {
                    first_error.note(format_args!("the frame at {}", cloud.stamp), &e);
                }
                seconds += t0.elapsed().as_secs_f64();
                // The fusion thread may have stopped; then the cloud is simply dropped.
                let _ = integrate_pool.send(cloud);
            }
            Integrated { stage: integrate, seconds, first_error }
        })?;

        // Stage 2: tracking, on this thread.
        let mut first_error = FirstError::default();
        let (mut frames_seen, mut track_s) = (0usize, 0.0);
        for fused in fused_rx {
            frames_seen += 1;
            let Fused { index, stamp, cloud, fusion } = fused;
            if let Err(e) = fusion {
                let _ = model_tx.send(track.model());
                first_error.note(format_args!("frame {index} at {stamp}"), &e);
                let _ = pool_tx.send(cloud);
                on_frame();
                continue;
            }
            let t0 = Instant::now();
            let (result, model) = track.track(&cloud);
            track_s += t0.elapsed().as_secs_f64();
            let _ = model_tx.send(model);
            if result.quality.is_good() {
                if integrate_tx.send((cloud, result.world_from_rgb)).is_err() {
                    break;
                }
            } else {
                tracing::debug!("frame {index} at {stamp}: not integrated ({:?})", result.quality);
                let _ = pool_tx.send(cloud);
            }
            on_frame();
        }
        // Hang up every channel the other stages may wait on (a fusion thread waiting for a cloud
        // from the pool must not wait for ever when integration has stopped).
        drop(model_tx);
        drop(integrate_tx);
        drop(pool_tx);
        let fuse_s = fuser.join().map_err(|_| anyhow!("the fusion thread panicked"))?;
        let integrated = integrator.join().map_err(|_| anyhow!("the integration thread panicked"))?;
        // The first error of either stage (fusion's first, as the sequential run would meet it
        // first whenever it comes no later).
        let first_error = first_error.0.or(integrated.first_error.0);
        let losses = track.odometry().losses().iter().map(|l| (l.start, l.recovered, l.frames)).collect();
        Ok(StagesOutput {
            integrated: integrated.stage.integrated(),
            map: integrated.stage.into_map(),
            trajectory: track.into_trajectory(),
            times: StageTimes { fuse_s, track_s, integrate_s: integrated.seconds },
            frames: frames_seen,
            losses,
            first_error,
        })
    })
}

//! `spectramap odometry`: track a log with the ICP odometry (fuse each RGB-D frame, register it
//! against the local map) and write the trajectory in TUM format; with `--gt`, score it.
//!
//! It runs the pipeline's own fuse and track stages with the same motion model (thermal/UV skew
//! compensation included), so its trajectory is the one `spectramap build` writes for the same
//! log and config, bit for bit; only the voxel map is not built.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use registration::FusedCloud;
use sensors::sync::Synchronizer;

use crate::exit;
use crate::pipeline::{FuseStage, MotionQueue, TrackStage};

/// Arguments of `spectramap odometry`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Example:\n  spectramap odometry out/sim/log.mcap --rig out/sim/gt/rig.json --out traj.tum \\\n      --gt out/sim/gt/groundtruth.tum\n\nA depth-only log (no thermal/UV topics) works the same; for the TUM bag, remap the topics\nin a config file ([topics] rgb = \"/camera/rgb/image_color\", depth = \"/camera/depth_registered/image_raw\")."
)]
pub struct Args {
    /// The log: a ROS 2 bag (.mcap) or a dataset folder.
    pub log: PathBuf,
    /// The rig file (JSON).
    #[arg(long)]
    pub rig: PathBuf,
    /// Where to write the trajectory (TUM: stamp tx ty tz qx qy qz qw, world_from_rgb, one line
    /// per RGB-D frame). Written atomically.
    #[arg(long)]
    pub out: PathBuf,
    /// Configuration (spectramap.toml); its [topics], [sync], [fusion] and [odometry] sections are used.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Ground-truth trajectory (TUM): prints ATE RMSE (rigid Umeyama alignment, no scale) and RPE.
    #[arg(long)]
    pub gt: Option<PathBuf>,
}

/// Runs `spectramap odometry`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let (rig, config, gt) = super::inputs::load(&args.rig, args.config.as_deref(), args.gt.as_deref())?;
    let source = sensors::log::open_source(&args.log, &config.topics, rig.thermal_kelvin_per_count)
        .with_context(|| format!("cannot open the log {}", args.log.display()))?;
    let mut sync = Synchronizer::new(source, config.sync.clone()).with_topics(&config.topics);
    let mut fuse = FuseStage::new(&rig, &config)?;
    let mut track = TrackStage::new(&rig, &config)?;
    let mut motion = MotionQueue::default();
    let mut cloud = FusedCloud::default();
    let (mut frames, mut good, mut degenerate, mut skipped) = (0usize, 0usize, 0usize, 0usize);
    let mut unobservable = 0usize;
    let mut track_s = Vec::new();
    let t0 = Instant::now();
    for frame in sync.by_ref() {
        let model = motion.take().unwrap_or_default();
        if let Err(e) = fuse.fuse(&frame, &model, &mut cloud) {
            // A frame that cannot be fused (e.g. its size disagrees with the rig) gets no pose.
            if skipped == 0 {
                tracing::warn!("frame {} at {}: {e:#}; such frames are skipped", frame.index, frame.rgbd.stamp());
            }
            skipped += 1;
            motion.publish(track.model());
            continue;
        }
        let (r, model) = track.track(&cloud);
        motion.publish(model);
        frames += 1;
        track_s.push(r.seconds);
        if r.quality.is_good() {
            good += 1;
        } else {
            tracing::info!("frame {} at {}: not integrated ({:?})", frame.index, r.stamp, r.quality);
        }
        if r.icp.as_ref().is_some_and(|i| i.degenerate_directions.iter().any(|d| !d.constrained_by_appearance)) {
            degenerate += 1;
        }
        if r.icp.as_ref().is_some_and(|i| i.unobservable) {
            unobservable += 1;
            tracing::info!(
                "frame {} at {}: the data cannot place the pose (std {:.1} mm along its weakest direction)",
                frame.index,
                r.stamp,
                r.icp.as_ref().map_or(0.0, |i| i.weakest_std_m * 1e3)
            );
        }
    }
    let losses = track.odometry().losses().to_vec();
    let traj = track.into_trajectory();
    if frames == 0 {
        anyhow::bail!("{}: no RGB-D frame could be tracked ({skipped} skipped)", args.log.display());
    }
    traj.save(&args.out).with_context(|| format!("writing the trajectory {}", args.out.display()))?;
    track_s.sort_by(|a, b| a.total_cmp(b));
    let median_ms = 1e3 * track_s[track_s.len() / 2];
    if !quiet {
        for w in sync.warnings() {
            eprintln!("warning: {w}");
        }
    }
    println!(
        "wrote {}: {frames} frames ({good} tracked, {skipped} skipped, {degenerate} geometrically degenerate and not held by appearance, {unobservable} unobservable: pose std above [odometry.tracking] max_pose_std_m), odometry {median_ms:.1} ms per frame (median), {:.1} s total",
        args.out.display(),
        t0.elapsed().as_secs_f64()
    );
    for l in &losses {
        match l.recovered {
            Some(r) => println!(
                "tracking lost at {} for {} frames (last failed {}), recovered at {r}{}",
                l.start,
                l.frames,
                l.last_failed,
                if l.map_reset { " with a new local map" } else { "" }
            ),
            None => println!("tracking lost at {} for {} frames, not recovered by the end", l.start, l.frames),
        }
    }
    if let Some(gt) = &gt {
        super::build::print_ate(&traj, gt);
    }
    Ok(if sync.is_partial() { exit::PARTIAL } else { exit::OK })
}

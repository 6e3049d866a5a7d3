//! `spectramap build`: offline map building from a ROS 2 MCAP bag or a dataset folder.

use std::path::PathBuf;

use anyhow::Context;
use sensors::Trajectory;

use crate::build_map::{build_map, BuildInput, BuildSummary};
use crate::exit;

/// Largest stamp difference between an estimated and a ground-truth pose that pairs them, seconds.
pub const GT_MATCH_TOL_S: f64 = 0.02;

/// Arguments of `spectramap build`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Example:\n  spectramap build out/sim/log.mcap --rig out/sim/gt/rig.json --out toilet.smap \\\n      --trajectory toilet.tum --gt out/sim/gt/groundtruth.tum\n\nRebuild with other settings (no re-recording): write `spectramap config --default > s.toml`,\nedit e.g. [map] voxel_size_m, and pass --config s.toml."
)]
pub struct Args {
    /// The log: a ROS 2 bag (.mcap) or a dataset folder (TUM layout + thermal/ + uv/).
    pub log: PathBuf,
    /// The rig file (JSON).
    #[arg(long)]
    pub rig: PathBuf,
    /// Where to write the map (.smap). Written atomically: an existing map is replaced only by a complete new one.
    #[arg(long)]
    pub out: PathBuf,
    /// Configuration (spectramap.toml); defaults for anything it leaves out.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also write the trajectory (TUM: stamp tx ty tz qx qy qz qw, world_from_rgb).
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Ground-truth trajectory (TUM) to score the odometry against (prints ATE and RPE).
    #[arg(long)]
    pub gt: Option<PathBuf>,
}

/// Runs `spectramap build`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let (rig, config, gt) = super::inputs::load(&args.rig, args.config.as_deref(), args.gt.as_deref())?;
    let (map, traj, summary) = build_map(&BuildInput { log: args.log.clone(), progress: !quiet }, &rig, &config)?;
    maps::file::save(&map, &args.out).with_context(|| format!("saving the map to {}", args.out.display()))?;
    if let Some(p) = &args.trajectory {
        traj.save(p)?;
    }
    print_summary(&summary, &args.out);
    if let Some(gt) = &gt {
        print_ate(&traj, gt);
    }
    Ok(if summary.partial { exit::PARTIAL } else { exit::OK })
}

/// Prints the build summary (frames, losses, map size, regions found, time) to stdout.
pub fn print_summary(s: &BuildSummary, out: &std::path::Path) {
    println!(
        "built {}: {} frames ({} integrated), {} voxels ({:.1} MB), {:.1} s ({:.1} frames/s; fuse {:.1} ms, track {:.1} ms, integrate {:.1} ms per frame)",
        out.display(),
        s.frames,
        s.integrated,
        s.voxels,
        s.map_bytes as f64 / 1e6,
        s.seconds,
        s.fps(),
        1e3 * s.stages.fuse_s / s.frames.max(1) as f64,
        1e3 * s.stages.track_s / s.frames.max(1) as f64,
        1e3 * s.stages.integrate_s / s.frames.max(1) as f64,
    );
    println!(
        "sync: {} RGB-D frames, {} with thermal, {} with UV (thermal skew median {:.1} ms, max {:.1} ms)",
        s.sync.rgbd_frames,
        s.sync.with_thermal,
        s.sync.with_uv,
        1e3 * s.sync.thermal_skew.median_s,
        1e3 * s.sync.thermal_skew.max_s
    );
    println!(
        "regions: {} contaminated (UV), {} heat traces (`spectramap query {} --contaminated` or `--heat` for details)",
        s.contaminated_regions,
        s.heat_regions,
        out.display()
    );
    for (start, recovered, frames) in &s.losses {
        match recovered {
            Some(r) => println!("tracking lost at {start} for {frames} frames, recovered at {r}"),
            None => println!("tracking lost at {start} for {frames} frames, not recovered by the end"),
        }
    }
    for w in &s.warnings {
        println!("warning: {w}");
    }
    if s.partial {
        println!("warning: part of the log was unreadable (see the warnings above); the map holds everything that could be read");
    }
}

/// Prints ATE and RPE of `traj` against `gt`.
pub fn print_ate(traj: &Trajectory, gt: &Trajectory) {
    match sensors::trajectory::evaluate(traj, gt, GT_MATCH_TOL_S) {
        Some(e) => println!(
            "ATE RMSE {:.2} mm (max {:.2} mm) over {} poses; RPE {:.2} mm, {:.3} deg per frame",
            1e3 * e.ate_rmse_m,
            1e3 * e.ate_max_m,
            e.matched,
            1e3 * e.rpe_trans_rmse_m,
            e.rpe_rot_rmse_deg
        ),
        None => println!("ATE: fewer than 3 poses matched the ground truth by stamp"),
    }
}

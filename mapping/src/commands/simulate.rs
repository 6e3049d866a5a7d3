//! `spectramap simulate`: a simulated walk through a room (`DIR/log.mcap`), a calibration set
//! (`DIR/calib/{rgb,thermal,uv}/NNN.png` + `board.json`) and the ground truth
//! (`DIR/gt/{groundtruth.tum, rig.json, regions.json, calib_views.json}`).

use std::path::PathBuf;

use anyhow::Context;
use sensors::log::{BagWriter, Topics};
use sensors::sim::{calibration_set, write_calibration_set, write_ground_truth, write_log, RenderMode, SimConfig, Simulator};
use sensors::{Board, Spectrum};

use crate::exit;

/// Arguments of `spectramap simulate`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example: spectramap simulate --scene toilet --frames 300 --seed 1 --out sim_toilet --calib-views 25")]
pub struct Args {
    /// The room: `toilet` (2 x 2.5 x 2.5 m) or `ward` (5 x 4 x 3 m).
    #[arg(long, default_value = "toilet")]
    pub scene: String,
    /// Number of RGB-D frames (30 Hz; UV at 30 Hz and thermal at 8.7 Hz over the same time).
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Seed of the walk and of all sensor noise (same seed, same bytes).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of calibration-board views to render (0 for none).
    #[arg(long, default_value_t = 25)]
    pub calib_views: usize,
    /// Cheaper rendering for long benchmark walks (RGB-D and UV ray cast at half resolution).
    #[arg(long)]
    pub fast: bool,
    /// Duration of one loop of the walk, seconds; 0 = the log's length (at least 8 s), stretched
    /// where needed so the rig moves at most 1.2 m/s and turns at most 135 deg/s.
    #[arg(long, default_value_t = 0.0)]
    pub walk_duration: f64,
}

/// Runs `spectramap simulate`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let cfg = SimConfig {
        scene: args.scene.clone(),
        frames: args.frames,
        seed: args.seed,
        render: if args.fast { RenderMode::Fast } else { RenderMode::Full },
        walk_duration_s: args.walk_duration,
        ..SimConfig::default()
    };
    if !(args.walk_duration.is_finite() && args.walk_duration >= 0.0) {
        anyhow::bail!("--walk-duration must be 0 (automatic) or a positive number of seconds, got {}", args.walk_duration);
    }
    let rgbd_hz = cfg.rgbd_hz;
    let mut sim = Simulator::new(cfg).with_context(|| format!("--scene {}", args.scene))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let rig = sim.rig().clone();

    let bag_path = args.out.join("log.mcap");
    let mut bag = BagWriter::create(&bag_path, &Topics::default(), rig.thermal_kelvin_per_count)
        .with_context(|| format!("creating {}", bag_path.display()))?;
    if let Some(&first) = sim.stamps(Spectrum::Rgb).first() {
        for s in Spectrum::ALL {
            if let Some(c) = rig.camera(s) {
                bag.write_camera_info(s, &c.camera, first).with_context(|| format!("writing {} camera_info", s.name()))?;
            }
        }
    }
    let total = sim.remaining() as u64;
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total) };
    bar.set_message("rendering");
    // Rendering and the bag's encoding + zstd compression run overlapped (same bytes as in sequence).
    write_log(&mut sim, bag, |n| bar.set_position(n)).with_context(|| format!("rendering and writing {}", bag_path.display()))?;
    bar.finish_and_clear();

    if args.calib_views > 0 {
        let set = calibration_set(&rig, &Board::default(), args.calib_views, args.seed);
        write_calibration_set(&set, rig.thermal_kelvin_per_count, &args.out).context("writing the calibration set")?;
    }
    let regions = sim.regions();
    write_ground_truth(&args.out, &sim.trajectory(), &rig, &regions).context("writing the ground truth")?;
    if !quiet {
        println!(
            "wrote {}: log.mcap ({} RGB-D, {} thermal, {} UV frames; walk loop {:.1} s, {:.0} % of it logged), {} calibration views, gt/ ({} regions)",
            args.out.display(),
            sim.stamps(Spectrum::Rgb).len(),
            sim.stamps(Spectrum::Thermal).len(),
            sim.stamps(Spectrum::Uv).len(),
            sim.walk_duration_s(),
            100.0 * (args.frames as f64 / rgbd_hz) / sim.walk_duration_s(),
            args.calib_views,
            regions.len()
        );
    }
    Ok(exit::OK)
}

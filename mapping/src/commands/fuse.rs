//! `spectramap fuse LOG --rig rig.json --frame N --mode MODE --out frame.ply [--png frame.png]`:
//! fuse one RGB-D frame of a recording with the thermal and UV frames paired with it, and write
//! the fused cloud as binary little-endian PLY (one vertex per pixel with valid depth, RGB camera
//! frame, metres) and, optionally, the fused image of the chosen colour mode as PNG.

use std::path::{Path, PathBuf};

use anyhow::Context;
use registration::fusion::{colourise, ColourMode, FuseInput, Fuser, FusionStats, MotionCompensation};
use registration::ply::{Column, Ply};
use registration::{flags, FusedCloud};
use sensors::sync::Synchronizer;
use sensors::{Rig, SyncedFrame, Trajectory};

use crate::config::SpectramapConfig;
use crate::exit;

/// Largest gap between trajectory poses that motion compensation interpolates across, seconds.
const MAX_POSE_GAP_S: f64 = 0.5;

/// Arguments of `spectramap fuse`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Example: spectramap fuse walk.mcap --rig rig.json --frame 40 --mode rgb-thermal-uv --out frame.ply --png frame.png\n\n\
    PLY vertex properties: x y z nx ny nz (metres, RGB camera frame), red green blue (colours of --mode),\n\
    temperature (kelvin, NaN where the thermal camera did not observe the point), uv (UV intensity as\n\
    sampled, NaN likewise), uv_score (the processed UV value the threshold applies to), flags (bits:\n\
    1 valid depth, 2 seen by thermal, 4 seen by UV, 8 hot, 16 UV highlight, 32 has normal), and\n\
    seen_thermal seen_uv hot uv_highlight (0/1 each)."
)]
pub struct Args {
    /// The recording: a ROS 2 MCAP bag or a TUM-style dataset folder.
    pub log: PathBuf,
    /// The rig file (intrinsics, distortion and cam_from_rgb of each camera).
    #[arg(long)]
    pub rig: PathBuf,
    /// 0-based index of the RGB-D frame in the log.
    #[arg(long)]
    pub frame: usize,
    /// Colours of the output: rgb, thermal, uv, rgb-thermal, rgb-uv or rgb-thermal-uv.
    #[arg(long, default_value = "rgb-thermal-uv")]
    pub mode: ColourMode,
    /// The PLY file to write (binary little-endian).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the fused image of --mode as PNG (pixels without depth keep their RGB colour).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// A spectramap.toml: `[topics]`, `[sync]` and `[fusion]` sections are used.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A TUM trajectory (world_from_rgb) to compensate the rig's motion across the thermal/UV skew.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
}

/// Runs `spectramap fuse`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let rig = Rig::load(&args.rig).with_context(|| format!("cannot use the rig file {}", args.rig.display()))?;
    let config = match &args.config {
        Some(p) => SpectramapConfig::load(p)?,
        None => SpectramapConfig::default(),
    };
    let trajectory = match &args.trajectory {
        Some(p) => Some(Trajectory::load(p).with_context(|| format!("cannot use the trajectory {}", p.display()))?),
        None => None,
    };
    let source = sensors::log::open_source(&args.log, &config.topics, rig.thermal_kelvin_per_count)
        .with_context(|| format!("cannot open the recording {}", args.log.display()))?;
    let mut sync = Synchronizer::new(source, config.sync.clone()).with_topics(&config.topics);
    let frame = find_frame(&mut sync, args.frame, &args.log)?;

    let motion = trajectory.as_ref().and_then(|t| {
        MotionCompensation::from_trajectory(
            t,
            frame.rgbd.stamp(),
            frame.thermal.as_ref().map(|f| f.stamp),
            frame.uv.as_ref().map(|f| f.stamp),
            MAX_POSE_GAP_S,
        )
    });
    if trajectory.is_some() && motion.is_none() {
        tracing::warn!(
            "the trajectory has no poses around frame {} (stamp {}); fusing without motion compensation",
            args.frame,
            frame.rgbd.stamp()
        );
    }
    let mut fuser = Fuser::new(&rig, &config.fusion).context("invalid [fusion] configuration")?;
    let mut cloud = FusedCloud::default();
    let stats = fuser
        .fuse(FuseInput::from(&frame), motion.as_ref(), &mut cloud)
        .with_context(|| format!("frame {} of {} does not fit the rig {}", args.frame, args.log.display(), args.rig.display()))?;

    let colours = colourise(&cloud, args.mode);
    let ply = cloud_to_ply(&cloud, &colours, args.mode, &stats)?;
    ply.save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    if let Some(png) = &args.png {
        write_png(png, cloud.width, cloud.height, &colours)?;
    }
    if !quiet {
        print_summary(&args, &stats);
    }
    Ok(if sync.is_partial() { exit::PARTIAL } else { exit::OK })
}

/// Reads synced frames until the one with RGB-D index `index`.
fn find_frame(sync: &mut Synchronizer, index: usize, log: &Path) -> anyhow::Result<SyncedFrame> {
    let mut count = 0;
    while let Some(f) = sync.next_frame() {
        if f.index == index {
            return Ok(f);
        }
        count = f.index + 1;
        if f.index > index {
            break;
        }
    }
    anyhow::bail!("{}: --frame {index} is out of range: the recording has {count} RGB-D frames (0-based index)", log.display())
}

/// The PLY of one fused frame: a vertex per pixel with valid depth.
fn cloud_to_ply(cloud: &FusedCloud, colours: &[[u8; 3]], mode: ColourMode, stats: &FusionStats) -> anyhow::Result<Ply> {
    let idx: Vec<usize> = cloud.valid_indices().collect();
    let pick = |v: &[f32]| -> Vec<f32> { idx.iter().map(|&i| v[i]).collect() };
    let bit = |b: u8| -> Column { Column::U8(idx.iter().map(|&i| u8::from(cloud.flags[i] & b != 0)).collect()) };
    let mut ply = Ply::new(idx.len());
    ply.comment("spectramap fused frame: RGB camera frame (x right, y down, z forward), metres")
        .comment(format!("colour mode {mode}; temperature in kelvin, NaN = not observed; uv as sampled, NaN = not observed"))
        .comment("flags bits: 1 valid_depth 2 seen_thermal 4 seen_uv 8 hot 16 uv_highlight 32 has_normal")
        .comment(format!(
            "stamp {} thermal_skew_s {} uv_skew_s {} thermal_threshold_k {} uv_threshold {}",
            cloud.stamp,
            opt(stats.thermal_skew_s),
            opt(stats.uv_skew_s),
            opt(stats.thresholds.thermal_k.map(f64::from)),
            opt(stats.thresholds.uv.map(f64::from))
        ));
    let pos: Vec<[f32; 3]> = idx.iter().map(|&i| cloud.position[i]).collect();
    let nrm: Vec<[f32; 3]> = idx.iter().map(|&i| cloud.normal[i]).collect();
    let rgb: Vec<[u8; 3]> = idx.iter().map(|&i| colours[i]).collect();
    ply.add_vec3(["x", "y", "z"], &pos)?;
    ply.add_vec3(["nx", "ny", "nz"], &nrm)?;
    ply.add_rgb(["red", "green", "blue"], &rgb)?;
    ply.add("temperature", Column::F32(pick(&cloud.temperature)))?;
    ply.add("uv", Column::F32(pick(&cloud.uv)))?;
    ply.add("uv_score", Column::F32(pick(&cloud.uv_score)))?;
    ply.add("flags", Column::U8(idx.iter().map(|&i| cloud.flags[i]).collect()))?;
    ply.add("seen_thermal", bit(flags::SEEN_THERMAL))?;
    ply.add("seen_uv", bit(flags::SEEN_UV))?;
    ply.add("hot", bit(flags::HOT))?;
    ply.add("uv_highlight", bit(flags::UV_HIGHLIGHT))?;
    Ok(ply)
}

fn opt(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.6}")).unwrap_or_else(|| "none".into())
}

/// Writes an RGB image as PNG, atomically.
fn write_png(path: &Path, width: u32, height: u32, colours: &[[u8; 3]]) -> anyhow::Result<()> {
    use image::ImageEncoder;
    let raw: Vec<u8> = colours.iter().flatten().copied().collect();
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(&raw, width, height, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("cannot encode {}", path.display()))?;
    sensors::fsutil::write_atomic(path, &bytes).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn print_summary(args: &Args, s: &FusionStats) {
    let pct = |n: usize| if s.with_depth > 0 { 100.0 * n as f64 / s.with_depth as f64 } else { 0.0 };
    println!("frame {}: {} of {} pixels with depth", args.frame, s.with_depth, s.pixels);
    match s.thermal_skew_s {
        Some(skew) => println!(
            "thermal: skew {:+.1} ms{}, {} seen ({:.1} %), {} hidden, {} hot (threshold {} K, ambient {} K)",
            skew * 1e3,
            if s.thermal_motion_compensated { " (motion compensated)" } else { "" },
            s.seen_thermal,
            pct(s.seen_thermal),
            s.occluded_thermal,
            s.hot,
            s.thresholds.thermal_k.map_or("-".into(), |t| format!("{t:.2}")),
            s.thresholds.ambient_k.map_or("-".into(), |t| format!("{t:.2}")),
        ),
        None => println!("thermal: no frame paired with this RGB-D frame"),
    }
    match s.uv_skew_s {
        Some(skew) => println!(
            "uv: skew {:+.1} ms{}, {} seen ({:.1} %), {} hidden, {} highlighted (threshold {})",
            skew * 1e3,
            if s.uv_motion_compensated { " (motion compensated)" } else { "" },
            s.seen_uv,
            pct(s.seen_uv),
            s.occluded_uv,
            s.uv_highlight,
            s.thresholds.uv.map_or("-".into(), |t| format!("{t:.3}")),
        ),
        None => println!("uv: no frame paired with this RGB-D frame"),
    }
    println!("wrote {}{}", args.out.display(), args.png.as_ref().map(|p| format!(" and {}", p.display())).unwrap_or_default());
}

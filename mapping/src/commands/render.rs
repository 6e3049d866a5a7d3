//! `spectramap render`: a PNG of the map with contaminated regions outlined and labelled, heat
//! traces in warm tones, and a temperature colour bar.

use std::path::PathBuf;

use maps::{ColorMode, RenderConfig, View};

use crate::commands::query::{load_map, query_config_from};
use crate::exit;

/// Arguments of `spectramap render`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example: spectramap render room.smap --out room.png --view perspective --mode rgb-thermal-uv")]
pub struct Args {
    /// The map (.smap).
    pub map: PathBuf,
    /// The PNG to write.
    #[arg(long, value_name = "VIEW.png")]
    pub out: PathBuf,
    /// Viewpoint: top or perspective.
    #[arg(long, default_value = "top", value_parser = ["top", "perspective"])]
    pub view: String,
    /// Voxel colours: rgb, thermal, uv or rgb-thermal-uv.
    #[arg(long, default_value = "rgb-thermal-uv", value_parser = ["rgb", "thermal", "uv", "rgb-thermal-uv"])]
    pub mode: String,
    /// Image width, pixels.
    #[arg(long, default_value_t = 1200)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 900)]
    pub height: u32,
    /// A spectramap.toml whose [query] section sets the region thresholds.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Runs `spectramap render`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let mode =
        ColorMode::parse(&args.mode).ok_or_else(|| anyhow::anyhow!("--mode {}: expected rgb, thermal, uv or rgb-thermal-uv", args.mode))?;
    let view = if args.view == "perspective" { View::Perspective } else { View::Top };
    let cfg = query_config_from(args.config.as_deref())?;
    cfg.validate()?;
    let map = load_map(&args.map)?;
    let rc = RenderConfig { width: args.width.clamp(64, 16384), height: args.height.clamp(64, 16384), view, mode };
    let regions = maps::render::render_png(&map, &args.out, &rc, &cfg)?;
    if !quiet {
        eprintln!("wrote {} ({} voxels, {} regions marked)", args.out.display(), map.len(), regions.len());
    }
    Ok(exit::OK)
}

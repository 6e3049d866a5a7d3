//! `spectramap export`: the map as binary PLY, as MCAP for Foxglove, and its regions as CSV.

use std::path::PathBuf;

use maps::{export, query, ColorMode};

use crate::commands::query::{load_map, query_config_from};
use crate::exit;

/// Arguments of `spectramap export`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Example: spectramap export room.smap --ply room.ply --mode rgb-thermal-uv --mcap room.mcap --regions-csv regions.csv"
)]
pub struct Args {
    /// The map (.smap).
    pub map: PathBuf,
    /// Write a binary PLY of voxel centroids with normals, colours and statistics.
    #[arg(long, value_name = "OUT.ply")]
    pub ply: Option<PathBuf>,
    /// Colours of the PLY and MCAP points: rgb, thermal, uv or rgb-thermal-uv.
    #[arg(long, default_value = "rgb-thermal-uv", value_parser = ["rgb", "thermal", "uv", "rgb-thermal-uv"])]
    pub mode: String,
    /// Write an MCAP with a foxglove.PointCloud of the map and foxglove.SceneUpdate boxes of its regions.
    #[arg(long, value_name = "OUT.mcap")]
    pub mcap: Option<PathBuf>,
    /// Write the contaminated regions and heat traces as CSV.
    #[arg(long, value_name = "OUT.csv")]
    pub regions_csv: Option<PathBuf>,
    /// A spectramap.toml whose [query] section sets the region thresholds.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Runs `spectramap export`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    if args.ply.is_none() && args.mcap.is_none() && args.regions_csv.is_none() {
        anyhow::bail!("say what to write: --ply, --mcap and/or --regions-csv");
    }
    let mode =
        ColorMode::parse(&args.mode).ok_or_else(|| anyhow::anyhow!("--mode {}: expected rgb, thermal, uv or rgb-thermal-uv", args.mode))?;
    let cfg = query_config_from(args.config.as_deref())?;
    cfg.validate()?;
    let map = load_map(&args.map)?;
    let mut regions = query::contaminated(&map, &cfg);
    regions.extend(query::heat(&map, &cfg));
    if let Some(p) = &args.ply {
        export::write_ply(&map, p, mode, &cfg)?;
        if !quiet {
            eprintln!("wrote {} ({} voxels)", p.display(), map.len());
        }
    }
    if let Some(p) = &args.mcap {
        export::write_mcap(&map, &regions, p, mode, &cfg)?;
        if !quiet {
            eprintln!("wrote {} ({} voxels, {} regions)", p.display(), map.len(), regions.len());
        }
    }
    if let Some(p) = &args.regions_csv {
        export::write_regions_csv(&regions, p)?;
        if !quiet {
            eprintln!("wrote {} ({} regions)", p.display(), regions.len());
        }
    }
    Ok(exit::OK)
}

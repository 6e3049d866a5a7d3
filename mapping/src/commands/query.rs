//! `spectramap query`: where a map is contaminated, where heat traces are, and what the
//! cameras did not observe, as a table or as JSON.

use std::path::{Path, PathBuf};

use anyhow::Context;
use maps::query::{self, Coverage, QueryConfig, Region};

use crate::exit;

/// Arguments of `spectramap query`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example: spectramap query room.smap --contaminated --min-area 0.001 --json")]
pub struct Args {
    /// The map (.smap).
    pub map: PathBuf,
    /// List UV-contaminated regions.
    #[arg(long)]
    pub contaminated: bool,
    /// List heat traces.
    #[arg(long)]
    pub heat: bool,
    /// Report what the thermal and UV cameras observed, and the blind patches.
    #[arg(long)]
    pub coverage: bool,
    /// Smallest region reported, m^2 (default: the config's query.min_area_m2).
    #[arg(long, value_name = "M2")]
    pub min_area: Option<f64>,
    /// Heat traces are at least this much warmer than ambient, kelvin (default: query.delta_k).
    #[arg(long, value_name = "K")]
    pub delta: Option<f32>,
    /// UV highlight ratio threshold (default: query.tau).
    #[arg(long)]
    pub tau: Option<f32>,
    /// Minimum frames a voxel must have been observed in (default: query.min_observations).
    #[arg(long)]
    pub min_observations: Option<u32>,
    /// A spectramap.toml whose [query] section sets the defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print JSON: {"regions": [...]} (plus "coverage" with --coverage).
    #[arg(long)]
    pub json: bool,
}

/// Reads the `[query]` section of a spectramap.toml (defaults when absent).
pub fn query_config_from(path: Option<&Path>) -> anyhow::Result<QueryConfig> {
    let Some(path) = path else { return Ok(QueryConfig::default()) };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let doc: toml::Table = toml::from_str(&text).with_context(|| format!("{}: not valid TOML", path.display()))?;
    let cfg = match doc.get("query") {
        Some(v) => v.clone().try_into::<QueryConfig>().with_context(|| format!("{}: section [query]", path.display()))?,
        None => QueryConfig::default(),
    };
    Ok(cfg)
}

/// Loads a map, with the file named in any error.
pub fn load_map(path: &Path) -> anyhow::Result<maps::VoxelMap> {
    Ok(maps::file::load(path)?)
}

/// Runs `spectramap query`.
pub fn run(args: Args, _quiet: bool) -> anyhow::Result<u8> {
    let mut cfg = query_config_from(args.config.as_deref())?;
    if let Some(a) = args.min_area {
        cfg.min_area_m2 = a;
    }
    if let Some(d) = args.delta {
        cfg.delta_k = d;
    }
    if let Some(t) = args.tau {
        cfg.tau = t;
    }
    if let Some(n) = args.min_observations {
        cfg.min_observations = n;
    }
    cfg.validate()?;
    if !(args.contaminated || args.heat || args.coverage) {
        anyhow::bail!("say what to ask: --contaminated, --heat and/or --coverage");
    }
    let map = load_map(&args.map)?;
    let mut regions: Vec<Region> = Vec::new();
    if args.contaminated {
        regions.extend(query::contaminated(&map, &cfg));
    }
    if args.heat {
        regions.extend(query::heat(&map, &cfg));
    }
    let cov = args.coverage.then(|| query::coverage(&map, &cfg));
    if let Some(c) = &cov {
        regions.extend(c.regions.iter().cloned());
    }
    if args.json {
        let mut doc = serde_json::json!({ "regions": regions });
        if let Some(c) = &cov {
            doc["coverage"] = serde_json::json!({
                "surface_m2": c.surface_m2,
                "thermal_observed_m2": c.thermal_observed_m2,
                "thermal_percent": c.thermal_percent,
                "uv_observed_m2": c.uv_observed_m2,
                "uv_percent": c.uv_percent,
            });
        }
        emit(&format!("{}\n", serde_json::to_string_pretty(&doc)?))?;
    } else {
        emit(&table(&regions, cov.as_ref()))?;
    }
    Ok(exit::OK)
}

/// Writes to stdout; a closed pipe (`| head`) is not an error.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

/// The human-readable table of regions (and coverage).
pub fn table(regions: &[Region], cov: Option<&Coverage>) -> String {
    let mut s = String::new();
    if let Some(c) = cov {
        s.push_str(&format!(
            "surface mapped {:.3} m2; thermal observed {:.3} m2 ({:.1} %); UV observed {:.3} m2 ({:.1} %)\n",
            c.surface_m2, c.thermal_observed_m2, c.thermal_percent, c.uv_observed_m2, c.uv_percent
        ));
    }
    if regions.is_empty() {
        s.push_str("no regions\n");
        return s;
    }
    s.push_str(&format!(
        "{:>4} {:<10} {:<6} {:>9} {:>26} {:>6} {:>6} {:>9} {:>9}  {}\n",
        "id", "kind", "on", "area cm2", "centroid x, y, z (m)", "obs", "conf", "first s", "last s", "detail"
    ));
    for r in regions {
        let detail = match r.kind {
            maps::RegionKind::Uv => {
                format!("UV score mean {:.2} max {:.2}", r.mean_uv_score.unwrap_or(f32::NAN), r.max_uv_score.unwrap_or(f32::NAN))
            }
            maps::RegionKind::Heat => format!(
                "peak {:.2} K, mean {:.2} K, ambient {:.2} K",
                r.peak_temperature_k.unwrap_or(f32::NAN),
                r.mean_temperature_k.unwrap_or(f32::NAN),
                r.ambient_k.unwrap_or(f32::NAN)
            ),
            maps::RegionKind::Unobserved => format!("not seen by {}", r.blind_to.as_deref().unwrap_or("?")),
        };
        s.push_str(&format!(
            "{:>4} {:<10} {:<6} {:>9.1} {:>8.3},{:>8.3},{:>8.3} {:>6} {:>6.2} {:>9.2} {:>9.2}  {}\n",
            r.id,
            r.kind.name(),
            r.surface.name(),
            r.area_m2 * 1e4,
            r.centroid[0],
            r.centroid[1],
            r.centroid[2],
            r.observations,
            r.confidence,
            r.first_seen_s,
            r.last_seen_s,
            detail
        ));
    }
    s
}

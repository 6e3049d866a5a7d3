//! `spectramap config`: print the default configuration, or check a configuration file.

use std::path::PathBuf;

use crate::config::SpectramapConfig;
use crate::exit;

/// Arguments of `spectramap config`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  spectramap config --default > spectramap.toml\n  spectramap config --check spectramap.toml")]
pub struct Args {
    /// Print the default configuration, every field documented with its default.
    #[arg(long, conflicts_with = "check")]
    pub default: bool,
    /// Check a configuration file and print it in full (with defaults filled in).
    #[arg(long)]
    pub check: Option<PathBuf>,
}

/// Runs `spectramap config`.
pub fn run(args: Args, _quiet: bool) -> anyhow::Result<u8> {
    match args.check {
        Some(p) => print!("{}", SpectramapConfig::load(&p)?.documented_toml()),
        None => print!("{}", SpectramapConfig::default().documented_toml()),
    }
    Ok(exit::OK)
}

//! `spectramap calibrate` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap calibrate`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap calibrate` is not implemented in this build yet")
}

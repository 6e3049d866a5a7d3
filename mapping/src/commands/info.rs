//! `spectramap info` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap info`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap info`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap info` is not implemented in this build yet")
}

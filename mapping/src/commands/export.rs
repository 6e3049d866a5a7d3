//! `spectramap export` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap export`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap export`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap export` is not implemented in this build yet")
}

//! `spectramap query` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap query`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap query`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap query` is not implemented in this build yet")
}

//! `spectramap render` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap render`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap render`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap render` is not implemented in this build yet")
}

//! `spectramap config` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap config`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap config`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap config` is not implemented in this build yet")
}

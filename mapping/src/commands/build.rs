//! `spectramap build` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap build`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap build`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap build` is not implemented in this build yet")
}

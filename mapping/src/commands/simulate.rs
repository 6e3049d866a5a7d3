//! `spectramap simulate` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap simulate`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap simulate` is not implemented in this build yet")
}

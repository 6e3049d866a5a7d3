//! `spectramap demo` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap demo`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap demo`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap demo` is not implemented in this build yet")
}

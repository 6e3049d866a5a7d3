//! `spectramap fuse` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap fuse`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap fuse`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap fuse` is not implemented in this build yet")
}

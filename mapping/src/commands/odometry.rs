//! `spectramap odometry` (placeholder until its issue lands; it refuses to run rather than pretend).

/// Arguments of `spectramap odometry`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `spectramap odometry`.
pub fn run(_args: Args, _quiet: bool) -> anyhow::Result<u8> {
    anyhow::bail!("`spectramap odometry` is not implemented in this build yet")
}

//! The inputs `build` and `odometry` share: the rig, the configuration and an optional
//! ground-truth trajectory, each loaded with errors that name its file.

use std::path::Path;

use sensors::{Rig, Trajectory};

use crate::config::SpectramapConfig;

/// The rig (JSON), the configuration (defaults when `config` is `None`) and the ground truth (TUM).
pub fn load(rig: &Path, config: Option<&Path>, gt: Option<&Path>) -> anyhow::Result<(Rig, SpectramapConfig, Option<Trajectory>)> {
    let rig = Rig::load(rig)?;
    let config = match config {
        Some(p) => SpectramapConfig::load(p)?,
        None => SpectramapConfig::default(),
    };
    let gt = gt.map(Trajectory::load).transpose()?;
    Ok((rig, config, gt))
}

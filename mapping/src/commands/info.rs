//! `spectramap info LOG [--json]`: describe a recording before mapping it.
//!
//! Topic names come from, in increasing priority: the defaults, the `[topics]` table of
//! `--config spectramap.toml` (unknown keys refused by name; a `[sync]` table sets the skews), and
//! the `--topic-*` flags.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use sensors::log::info::describe;
use sensors::log::Topics;
use sensors::sync::SyncConfig;

use crate::exit;

/// Arguments of `spectramap info`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example: spectramap info walk.mcap --json\n         \
    spectramap info tum_fr3_cabinet_keyframes.mcap --topic-color /camera/rgb/image_color \
    --topic-depth /camera/depth_registered/image_raw --topic-color-info /camera/rgb/camera_info")]
pub struct Args {
    /// The recording: a ROS 2 MCAP bag or a TUM-style dataset folder.
    pub log: PathBuf,
    /// Print JSON: {"topics": {"<topic>": {"count", "encoding", "width", "height", "rate_hz", ...}}, "sync": {...}, ...}.
    #[arg(long)]
    pub json: bool,
    /// A spectramap.toml whose `[topics]` table names the topics (and `[sync]` the skews).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A rig file to check the recording against (image sizes, camera_info intrinsics).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Colour image topic [default: /camera/color/image_raw].
    #[arg(long)]
    pub topic_color: Option<String>,
    /// Aligned depth topic [default: /camera/aligned_depth_to_color/image_raw].
    #[arg(long)]
    pub topic_depth: Option<String>,
    /// Thermal image topic [default: /thermal/image_raw].
    #[arg(long)]
    pub topic_thermal: Option<String>,
    /// UV image topic [default: /uv/image_raw].
    #[arg(long)]
    pub topic_uv: Option<String>,
    /// Colour camera_info topic [default: /camera/color/camera_info].
    #[arg(long)]
    pub topic_color_info: Option<String>,
    /// Depth camera_info topic [default: /camera/aligned_depth_to_color/camera_info].
    #[arg(long)]
    pub topic_depth_info: Option<String>,
    /// Thermal camera_info topic [default: /thermal/camera_info].
    #[arg(long)]
    pub topic_thermal_info: Option<String>,
    /// UV camera_info topic [default: /uv/camera_info].
    #[arg(long)]
    pub topic_uv_info: Option<String>,
}

/// The `[topics]` and `[sync]` sections of a `spectramap.toml` (the whole file is validated:
/// unknown keys are refused by name).
pub fn load_config(path: &Path) -> anyhow::Result<(Topics, SyncConfig)> {
    let cfg = crate::config::SpectramapConfig::load(path)?;
    Ok((cfg.topics, cfg.sync))
}

impl Args {
    /// The topic names and sync settings these arguments select.
    pub fn topics_and_sync(&self) -> anyhow::Result<(Topics, SyncConfig)> {
        let (mut t, sync) = match &self.config {
            Some(p) => load_config(p)?,
            None => (Topics::default(), SyncConfig::default()),
        };
        for (flag, slot) in [
            (&self.topic_color, &mut t.color),
            (&self.topic_depth, &mut t.depth),
            (&self.topic_thermal, &mut t.thermal),
            (&self.topic_uv, &mut t.uv),
            (&self.topic_color_info, &mut t.color_info),
            (&self.topic_depth_info, &mut t.depth_info),
            (&self.topic_thermal_info, &mut t.thermal_info),
            (&self.topic_uv_info, &mut t.uv_info),
        ] {
            if let Some(v) = flag {
                *slot = v.clone();
            }
        }
        Ok((t, sync))
    }
}

/// Runs `spectramap info`; exit code PARTIAL if part of the log is unreadable.
pub fn run(args: Args, _quiet: bool) -> anyhow::Result<u8> {
    let (topics, sync) = args.topics_and_sync()?;
    if !args.log.exists() {
        anyhow::bail!("{}: no such recording (an MCAP file or a dataset folder)", args.log.display());
    }
    // SensorError's message already names the file and the cause: no chain to print.
    let flat = |e: sensors::SensorError| anyhow::anyhow!("{e}");
    let rig = args.rig.as_deref().map(sensors::Rig::load).transpose().map_err(flat)?;
    let mut info = describe(&args.log, &topics, &sync).map_err(flat)?;
    if let Some(rig) = &rig {
        info.check_rig(rig, &topics);
    }
    let text = if args.json { serde_json::to_string_pretty(&info)? + "\n" } else { info.to_text() };
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        // A closed pipe (`| head`) is the reader's choice, not a failure.
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            return Err(e).context("writing to stdout");
        }
    }
    Ok(if info.partial { exit::PARTIAL } else { exit::OK })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_topics_are_read_and_unknown_keys_named() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("spectramap.toml");
        std::fs::write(&p, "[topics]\ncolor = \"/c\"\n[sync]\nmax_thermal_skew_s = 0.1\n").expect("write");
        let (t, s) = load_config(&p).expect("load");
        assert_eq!((t.color.as_str(), t.uv.as_str()), ("/c", "/uv/image_raw"));
        assert_eq!(s.max_thermal_skew_s, 0.1);
        std::fs::write(&p, "[topics]\ncolour = \"/c\"\n").expect("write");
        let e = load_config(&p).expect_err("unknown key").to_string();
        assert!(e.contains("colour") && e.contains("spectramap.toml"), "{e}");
    }
}

//! Building a map from a log: decoding in a thread of its own ahead of the pipeline's stages
//! ([`crate::overlap`]), with progress,
//! warnings and a summary. Used by `spectramap build` and `spectramap demo`.

use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use sensors::sync::{SyncStats, SyncWarning, Synchronizer};
use sensors::{Rig, Stamp, Trajectory};

use crate::config::SpectramapConfig;
use crate::overlap::{self, StagesOutput};
use crate::pipeline::StageTimes;

/// What `build` did, for its summary line and for scripts.
#[derive(Debug, Clone)]
pub struct BuildSummary {
    /// RGB-D frames processed.
    pub frames: usize,
    /// Frames integrated into the map (tracking trusted).
    pub integrated: usize,
    /// Tracking losses: (first failed stamp, recovery stamp if it recovered, failed frames).
    pub losses: Vec<(Stamp, Option<Stamp>, usize)>,
    /// Occupied voxels in the map.
    pub voxels: usize,
    /// Bytes the map holds in memory.
    pub map_bytes: usize,
    /// Sync statistics (pairing, skews).
    pub sync: SyncStats,
    /// Sync warnings (out-of-order stamps, gaps, unreadable messages).
    pub warnings: Vec<String>,
    /// Whether part of the log was unreadable.
    pub partial: bool,
    /// Wall-clock seconds for the whole build.
    pub seconds: f64,
    /// Seconds per stage summed over frames.
    pub stages: StageTimes,
    /// Contaminated (UV) regions the map holds with the config's `[query]` settings.
    pub contaminated_regions: usize,
    /// Heat traces the map holds with the config's `[query]` settings.
    pub heat_regions: usize,
}

impl BuildSummary {
    /// Frames per second over the whole build.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

/// Where the log comes from and how the build reports.
#[derive(Debug, Clone)]
pub struct BuildInput {
    /// An MCAP bag or a dataset folder.
    pub log: PathBuf,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// Builds the map of `input.log` with `rig` and `config`; returns the map, the trajectory and the summary.
pub fn build_map(input: &BuildInput, rig: &Rig, config: &SpectramapConfig) -> anyhow::Result<(maps::VoxelMap, Trajectory, BuildSummary)> {
    let t0 = Instant::now();
    let source = sensors::log::open_source(&input.log, &config.topics, rig.thermal_kelvin_per_count)
        .with_context(|| format!("cannot open the log {}", input.log.display()))?;
    let source_hash = content_hash(&input.log).ok();
    let expected = source.expected_frames();
    let sync = Synchronizer::new(source, config.sync.clone()).with_topics(&config.topics);

    // Decode and synchronise in a thread of its own, a bounded number of frames ahead.
    let (tx, rx) = sync_channel(config.pipeline.prefetch_frames);
    let reader = std::thread::Builder::new().name("decode".into()).spawn(move || {
        let mut sync = sync;
        for frame in sync.by_ref() {
            if tx.send(frame).is_err() {
                break;
            }
        }
        let warnings: Vec<SyncWarning> = sync.warnings().to_vec();
        (sync.stats(), warnings, sync.is_partial())
    })?;

    let bar = progress_bar(input.progress, expected);
    let run = if config.pipeline.overlap_stages { overlap::run_overlapped } else { overlap::run_sequential };
    let out = run(rig, config, rx, || bar.inc(1));
    bar.finish_and_clear();
    let (sync_stats, sync_warnings, partial) = reader.join().map_err(|_| anyhow::anyhow!("the decode thread panicked"))?;
    let out = out?;

    let StagesOutput { mut map, trajectory, times: stages, frames, integrated, losses, first_error } = out;
    fill_header(&mut map, rig, config, source_hash, &trajectory);
    let mut warnings: Vec<String> = sync_warnings.iter().map(|w| w.to_string()).collect();
    warnings.extend(first_error);
    let contaminated_regions = maps::query::contaminated(&map, &config.query).len();
    let heat_regions = maps::query::heat(&map, &config.query).len();
    let summary = BuildSummary {
        frames,
        integrated,
        losses,
        voxels: map.len(),
        map_bytes: map.memory_bytes(),
        sync: sync_stats,
        warnings,
        partial,
        seconds: t0.elapsed().as_secs_f64(),
        stages,
        contaminated_regions,
        heat_regions,
    };
    Ok((map, trajectory, summary))
}

/// Records in the map's header what it was built from. The creation time is the capture time of
/// the newest frame in it, so that the same log and config give a bit-identical file.
fn fill_header(map: &mut maps::VoxelMap, rig: &Rig, config: &SpectramapConfig, source_hash: Option<String>, traj: &Trajectory) {
    let meta = map.meta_mut();
    meta.rig = Some(rig.to_json());
    meta.source_hash = source_hash;
    meta.config_toml = Some(config.to_toml());
    if let Some(last) = traj.stamps.last() {
        meta.created_unix_s = last.0.div_euclid(1_000_000_000);
    }
}

/// A content hash of a log (CRC-32 of every file byte, with the length), hex.
pub fn content_hash(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let mut h = crc32fast::Hasher::new();
    let mut len = 0u64;
    let mut add_file = |p: &Path| -> std::io::Result<()> {
        let mut f = std::fs::File::open(p)?;
        let mut buf = vec![0u8; 1 << 20];
        loop {
            let n = f.read(&mut buf)?;
            if n == 0 {
                return Ok(());
            }
            len += n as u64;
            h.update(&buf[..n]);
        }
    };
    if path.is_dir() {
        // A dataset folder: its stamp lists identify the recording.
        for list in ["rgb.txt", "depth.txt", "thermal.txt", "uv.txt"] {
            let p = path.join(list);
            if p.exists() {
                add_file(&p)?;
            }
        }
    } else {
        add_file(path)?;
    }
    Ok(format!("crc32:{:08x}:len:{len}", h.finalize()))
}

/// The build's progress bar: frames, frames per second and, when the log says how many RGB-D
/// frames it holds, a bar with the ETA.
fn progress_bar(show: bool, expected_frames: Option<usize>) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let (bar, template) = match expected_frames {
        Some(n) if n > 0 => {
            (ProgressBar::new(n as u64), "{bar:30} {pos}/{len} frames  {per_sec}  ETA {eta}  elapsed {elapsed_precise}  {msg}")
        }
        _ => (ProgressBar::new_spinner(), "{spinner} {pos} frames  {per_sec}  {elapsed_precise}  {msg}"),
    };
    bar.set_style(ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar
}

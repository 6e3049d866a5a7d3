//! Peak memory of saving the 1 M-voxel bench map (57 MB file): the streamed `file::save`
//! against encoding the whole file into one buffer first and writing that (what `save` did
//! before it streamed). The process's peak RSS (VmHWM) is reset through `/proc/self/clear_refs`
//! before each, so each figure is the peak during that save minus the RSS before it.
//!
//! ```text
//! cargo run --release -p maps --example save_rss -- [DIR]
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::time::Instant;

use maps::file;

/// A field of /proc/self/status in kB.
fn status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Resets the peak RSS to the current RSS (Linux: write 5 to clear_refs).
fn reset_peak() -> std::io::Result<()> {
    std::fs::OpenOptions::new().write(true).open("/proc/self/clear_refs")?.write_all(b"5")
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let map = common::million_voxel_map();
    let path = dir.join("save_rss.smap");
    for round in 0..2 {
        for streamed in [false, true] {
            reset_peak()?;
            let before = status_kb("VmRSS:").ok_or("no VmRSS")?;
            let t = Instant::now();
            if streamed {
                file::save(&map, &path)?;
            } else {
                let bytes = file::encode(&map);
                sensors::fsutil::write_atomic_with(&path, |w| w.write_all(&bytes))?;
            }
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let peak = status_kb("VmHWM:").ok_or("no VmHWM")?;
            println!(
                "round {round} {:<28} {:7.1} ms, peak RSS {:6.1} MB = {:6.1} MB before + {:5.1} MB during the save ({} voxels, {} bytes)",
                if streamed { "streamed save" } else { "whole-buffer encode + write" },
                ms,
                peak as f64 / 1024.0,
                before as f64 / 1024.0,
                peak.saturating_sub(before) as f64 / 1024.0,
                map.len(),
                std::fs::metadata(&path)?.len()
            );
        }
    }
    let back = file::load(&path)?;
    println!("loaded back equal: {}", back == map);
    let _ = std::fs::remove_file(&path);
    Ok(())
}

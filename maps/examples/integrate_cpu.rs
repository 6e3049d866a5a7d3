//! Integration cost per 640x480 fused frame, as process CPU time (from `/proc/self/stat`, so it
//! is not inflated by other processes on a loaded machine) and wall time, plus a checksum of
//! every voxel so two builds (or two thread counts) can be compared bit for bit:
//!
//! ```text
//! cargo run --release -p maps --example integrate_cpu -- [FRAMES]
//! RAYON_NUM_THREADS=1 cargo run --release -p maps --example integrate_cpu
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use maps::{Integrator, MapConfig, VoxelMap};
use sensors::Stamp;

/// utime + stime of this process, seconds (Linux clock ticks of 10 ms).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::args().nth(1).map(|a| a.parse()).transpose()?.unwrap_or(200);
    let scene = common::Scene::floor();
    let poses = common::ring_poses(8, 0.8);
    let clouds: Vec<_> =
        poses.iter().enumerate().map(|(k, p)| common::render(&scene, p, 640, 480, 525.0, Stamp::from_secs(k as f64 * 0.1), true)).collect();
    let mut map = VoxelMap::new(MapConfig::default())?;
    let mut integ = Integrator::new();
    for (c, p) in clouds.iter().zip(&poses) {
        integ.integrate(&mut map, c, p)?;
    }
    let mut wall = Vec::with_capacity(frames);
    let cpu0 = cpu_seconds().ok_or("cannot read /proc/self/stat")?;
    let t0 = Instant::now();
    for k in 0..frames {
        let i = k % clouds.len();
        let t = Instant::now();
        integ.integrate(&mut map, &clouds[i], &poses[i])?;
        wall.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let total = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds().ok_or("cannot read /proc/self/stat")? - cpu0;
    wall.sort_by(|a, b| a.total_cmp(b));
    let mut h = crc32fast::Hasher::new();
    for (v, vx) in map.voxels() {
        h.update(format!("{v:?}{vx:?}").as_bytes());
    }
    println!(
        "{frames} frames, {} threads: CPU {:.2} ms/frame, wall median {:.2} ms (min {:.2}, total {:.2} ms/frame); map {} voxels, checksum {:08x}",
        rayon::current_num_threads(),
        cpu / frames as f64 * 1e3,
        wall[frames / 2],
        wall[0],
        total / frames as f64 * 1e3,
        map.len(),
        h.finalize()
    );
    Ok(())
}

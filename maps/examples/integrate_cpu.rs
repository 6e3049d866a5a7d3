//! Integration cost per 640x480 fused frame, as process CPU time (from `/proc/self/stat`, so it
//! is not inflated by other processes on a loaded machine) and wall time, plus a checksum of
//! every voxel so two builds (or two thread counts) can be compared bit for bit:
//!
//! ```text
//! cargo run --release -p maps --example integrate_cpu -- [FRAMES] [--sim[=N]] [--incidence=DEG]
//! RAYON_NUM_THREADS=1 cargo run --release -p maps --example integrate_cpu
//! ```
//!
//! Default input: 8 exact views of a floor (every pixel has depth). `--sim`: 30 frames (every
//! 10th; `--sim=N`: N frames evenly spaced) of the simulator's 300-frame toilet walk, fused by registration's `Fuser` at their
//! true poses (noisy depth with holes, walls, fixtures: what `spectramap build` integrates).
//! Either way the map is first warmed with every input frame once, then `FRAMES` integrations
//! cycle through them. `--incidence=DEG` sets both of the map's incidence limits
//! (`max_uv_incidence_deg`, `max_thermal_incidence_deg`; 90 keeps every view, as before they existed).

#[path = "../tests/common/mod.rs"]
mod common;

use common::cpu_seconds;

use std::time::Instant;

use maps::{Integrator, MapConfig, VoxelMap};
use nalgebra::Isometry3;
use registration::FusedCloud;
use sensors::Stamp;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sim = args.iter().find_map(|a| if a == "--sim" { Some(Ok(30)) } else { a.strip_prefix("--sim=").map(|n| n.parse::<usize>()) });
    let sim = sim.transpose()?.map(|n| n.clamp(1, 300));
    let frames: usize = args.iter().find(|a| !a.starts_with("--")).map(|a| a.parse()).transpose()?.unwrap_or(200);
    let incidence = args.iter().find_map(|a| a.strip_prefix("--incidence=").map(|d| d.parse::<f32>())).transpose()?;
    let t_in = Instant::now();
    let (input, cfg): (Vec<(FusedCloud, Isometry3<f64>)>, MapConfig) = if let Some(n) = sim {
        (common::sim::toilet_walk(300, (0..n).map(|k| k * 300 / n)), common::sim::toilet_map_config())
    } else {
        let scene = common::Scene::floor();
        let poses = common::ring_poses(8, 0.8);
        let clouds = poses
            .iter()
            .enumerate()
            .map(|(k, p)| (common::render(&scene, p, 640, 480, 525.0, Stamp::from_secs(k as f64 * 0.1), true), *p))
            .collect();
        (clouds, MapConfig::default())
    };
    let valid: usize = input.iter().map(|(c, _)| c.valid_count()).sum();
    eprintln!(
        "{} input frames ({:.1} s to make), {:.1} % of pixels with depth",
        input.len(),
        t_in.elapsed().as_secs_f64(),
        100.0 * valid as f64 / input.iter().map(|(c, _)| c.len()).sum::<usize>().max(1) as f64
    );
    let cfg = match incidence {
        Some(d) => MapConfig { max_uv_incidence_deg: d, max_thermal_incidence_deg: d, ..cfg },
        None => cfg,
    };
    let mut map = VoxelMap::new(cfg)?;
    let mut integ = Integrator::new();
    let mut stats = Vec::new();
    for (c, p) in &input {
        stats.push(integ.integrate(&mut map, c, p)?);
    }
    if let Some(s) = stats.last() {
        eprintln!("last warm-up frame: {s:?}");
    }
    let mut wall = Vec::with_capacity(frames);
    let cpu0 = cpu_seconds().ok_or("cannot read /proc/self/stat")?;
    let t0 = Instant::now();
    for k in 0..frames {
        let (c, p) = &input[k % input.len()];
        let t = Instant::now();
        integ.integrate(&mut map, c, p)?;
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

//! Every query's answer in full (coverage figures, and per region its id, kind, voxel count,
//! area, centroid, bounding box, normal and a checksum of its voxel list), so that two builds
//! can be diffed line by line on the same map:
//!
//! ```text
//! cargo run --release -p maps --example query_dump -- bench          # the 1 M-voxel bench map
//! cargo run --release -p maps --example query_dump -- sim [FRAMES]   # the simulated toilet walk (default 30 frames)
//! cargo run --release -p maps --example query_dump -- MAP.smap       # a saved map (e.g. the demo's)
//! ```
//!
//! With `sim`, FRAMES up to 300 are evenly spaced frames of a 300-frame walk, more are every
//! frame of a FRAMES-frame walk; `--scene=ward` walks the simulator's ward instead of the
//! toilet, `--seeds=K` integrates the walks of seeds 1 to K (each as above) into one map, and
//! `--voxel=M` sets the voxel size (metres, default 0.01), and `--save=MAP.smap` keeps the map
//! built.

#[path = "../tests/common/mod.rs"]
mod common;

use maps::{file, query, Integrator, QueryConfig, Region, VoxelMap};

fn print(kind: &str, regions: &[Region]) {
    println!("{kind}: {} regions", regions.len());
    for r in regions {
        let mut h = crc32fast::Hasher::new();
        for v in &r.voxels {
            for c in v {
                h.update(&c.to_le_bytes());
            }
        }
        println!(
            "  {} {} voxels {} area {:e} centroid {:?} bbox {:?} {:?} normal {:?} surface {} obs {} conf {} blind {:?} voxel crc {:08x}",
            r.id,
            r.kind.name(),
            r.voxel_count,
            r.area_m2,
            r.centroid,
            r.bbox_min,
            r.bbox_max,
            r.normal,
            r.surface.name(),
            r.observations,
            r.confidence,
            r.blind_to,
            h.finalize()
        );
    }
}

/// A point callgrind can dump at (see `main`); does nothing.
#[inline(never)]
fn mark() {
    std::hint::black_box(());
}

/// Calls [`mark`] on every rayon worker and on this thread.
fn mark_every_thread() {
    rayon::broadcast(|_| mark());
    mark();
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let what = std::env::args().nth(1).unwrap_or_else(|| "bench".into());
    let map: VoxelMap = match what.as_str() {
        "bench" => common::million_voxel_map(),
        "sim" => {
            let args: Vec<String> = std::env::args().skip(2).collect();
            let n: usize = args.iter().find(|a| !a.starts_with("--")).map(|a| a.parse()).transpose()?.unwrap_or(30).clamp(1, 3000);
            let scene = args.iter().find_map(|a| a.strip_prefix("--scene=")).unwrap_or("toilet");
            // Up to 300 frames: n evenly spaced frames of a 300-frame walk (as before); more: a
            // walk of n frames.
            let walk = n.max(300);
            let mut cfg = common::sim::toilet_map_config();
            if let Some(v) = args.iter().find_map(|a| a.strip_prefix("--voxel=")) {
                cfg.voxel_size_m = v.parse()?;
            }
            let mut map = VoxelMap::new(cfg)?;
            let mut integ = Integrator::new();
            let mut failed = None;
            let seeds: u64 = args.iter().find_map(|a| a.strip_prefix("--seeds=")).map(|a| a.parse()).transpose()?.unwrap_or(1).max(1);
            for seed in 1..=seeds {
                common::sim::walk_each(scene, seed, walk, (0..n).map(|k| k * walk / n), |cloud, pose| {
                    if let Err(e) = integ.integrate(&mut map, &cloud, &pose) {
                        failed.get_or_insert(e);
                    }
                });
            }
            if let Some(e) = failed {
                return Err(e.into());
            }
            if let Some(path) = args.iter().find_map(|a| a.strip_prefix("--save=")) {
                file::save(&map, std::path::Path::new(path))?;
            }
            map
        }
        path => file::load(std::path::Path::new(path))?,
    };
    println!("{} voxels in {} blocks", map.len(), map.block_count());
    let q = QueryConfig::default();
    // Every thread passes `mark` just before and just after the coverage query, so that
    // callgrind (`--separate-threads=yes --dump-after='*query_dump::mark'`) dumps each thread's
    // share of coverage on its own: a dump triggered by a function counts only its own thread.
    mark_every_thread();
    let cov = query::coverage(&map, &q);
    mark_every_thread();
    println!(
        "coverage: surface {:e} m2, thermal {:e} m2 ({:e} %), uv {:e} m2 ({:e} %)",
        cov.surface_m2, cov.thermal_observed_m2, cov.thermal_percent, cov.uv_observed_m2, cov.uv_percent
    );
    print("unobserved", &cov.regions);
    print("contaminated", &query::contaminated(&map, &q));
    print("heat", &query::heat(&map, &q));
    Ok(())
}

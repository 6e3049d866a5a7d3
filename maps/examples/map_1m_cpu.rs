//! Save, load and query (heat, contaminated, coverage) figures of the 1 M-voxel bench map (a 10 m x 10 m floor at 1 cm, 1 %
//! UV-highlighted, 1 % warm; the same map as `benches/map.rs`), as process CPU time (from
//! `/proc/self/stat`, so other processes on a loaded machine do not inflate it) and wall time
//! per call, median over `REPEATS` calls (default 10):
//!
//! ```text
//! cargo run --release -p maps --example map_1m_cpu -- [REPEATS] [DIR]
//! ```
//!
//! `DIR` (default the system temp dir) holds the `.smap` file while it runs. A third argument
//! `MAP.smap` measures that map instead of the bench map (e.g. a simulated walk saved by
//! `query_dump sim ... --save=MAP.smap`).

#[path = "../tests/common/mod.rs"]
mod common;

use common::cpu_seconds;

use std::time::Instant;

use maps::{file, query, QueryConfig};

/// Runs `f` `n` times; prints CPU ms per call and the wall median and minimum.
fn measure<T>(name: &str, n: usize, mut f: impl FnMut() -> T) -> Result<T, Box<dyn std::error::Error>> {
    let mut wall = Vec::with_capacity(n);
    let cpu0 = cpu_seconds().ok_or("cannot read /proc/self/stat")?;
    let mut last = None;
    for _ in 0..n {
        let t = Instant::now();
        last = Some(std::hint::black_box(f()));
        wall.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let cpu = cpu_seconds().ok_or("cannot read /proc/self/stat")? - cpu0;
    wall.sort_by(|a, b| a.total_cmp(b));
    println!("{name:<22} CPU {:7.1} ms/call   wall median {:7.1} ms (min {:7.1})", cpu / n as f64 * 1e3, wall[n / 2], wall[0]);
    last.ok_or_else(|| "no repeat".into())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args().nth(1).map(|a| a.parse()).transpose()?.unwrap_or(10).max(1);
    let dir = std::env::args().nth(2).map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let map = match std::env::args().nth(3) {
        Some(p) => file::load(std::path::Path::new(&p))?,
        None => common::million_voxel_map(),
    };
    let path = dir.join(format!("map_1m_cpu_{}.smap", std::process::id()));
    println!(
        "{} voxels in {} blocks, {} threads; {:.1} bytes per voxel in memory",
        map.len(),
        map.block_count(),
        rayon::current_num_threads(),
        map.memory_bytes() as f64 / map.len() as f64
    );
    let bytes = measure("encode", n, || file::encode(&map))?;
    println!("  file {} bytes, crc32 {:08x}", bytes.len(), crc32fast::hash(&bytes));
    measure("save (atomic, fsync)", n, || file::save(&map, &path))??;
    measure("load (checks + crc)", n, || file::load(&path))??;
    let back = file::load(&path)?;
    if back != map {
        return Err("the loaded map differs from the saved one".into());
    }
    let q = QueryConfig::default();
    let heat = measure("query heat", n, || query::heat(&map, &q))?;
    let cont = measure("query contaminated", n, || query::contaminated(&map, &q))?;
    println!("  {} heat traces, {} contaminated regions (join_gap_m {})", heat.len(), cont.len(), q.join_gap_m);
    // The same two queries joining touching voxels only (no gap search), for comparison.
    let q0 = QueryConfig { join_gap_m: 0.0, ..QueryConfig::default() };
    let heat0 = measure("query heat, no gap", n, || query::heat(&map, &q0))?;
    let cont0 = measure("query contam., no gap", n, || query::contaminated(&map, &q0))?;
    println!("  {} heat traces, {} contaminated regions (join_gap_m 0)", heat0.len(), cont0.len());
    let cov = measure("query coverage", n, || query::coverage(&map, &q))?;
    println!("  coverage: surface {:.3} m^2, thermal {:.1} %, UV {:.1} %", cov.surface_m2, cov.thermal_percent, cov.uv_percent);
    std::fs::remove_file(&path).ok();
    Ok(())
}

//! Writes a small synthetic map (a floor with a 10 cm UV stain and a 6 cm warm print, seen
//! from a ring of 12 poses) to the given `.smap` path, to try `spectramap query/export/render`:
//!
//! ```text
//! cargo run -p maps --example synthetic_map -- /tmp/floor.smap
//! spectramap query /tmp/floor.smap --contaminated --heat --coverage
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use maps::{file, Integrator, MapConfig, VoxelMap};
use sensors::Stamp;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).ok_or("usage: synthetic_map OUT.smap")?;
    let scene = common::Scene::floor();
    let mut map = VoxelMap::new(MapConfig::default())?;
    let mut integ = Integrator::new();
    for (k, p) in common::ring_poses(12, 0.8).iter().enumerate() {
        let cloud = common::render(&scene, p, 640, 480, 525.0, Stamp::from_secs(k as f64 * 0.2), true);
        integ.integrate(&mut map, &cloud, p)?;
    }
    map.meta_mut().source_hash = Some("synthetic".into());
    file::save(&map, std::path::Path::new(&out))?;
    println!(
        "wrote {out}: {} voxels in {} blocks, {:.1} bytes per voxel",
        map.len(),
        map.block_count(),
        map.memory_bytes() as f64 / map.len() as f64
    );
    Ok(())
}

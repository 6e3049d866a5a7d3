//! Test maps for the query tests: voxels with given normals and no statistics.

use crate::block::{block_of, local_index, VoxelIndex};
use crate::map::{MapConfig, VoxelMap};

/// A map (default configuration) whose voxels `vs` have the unit normals `ns` (zero: unknown).
pub fn map_with_normals(vs: &[VoxelIndex], ns: &[[f32; 3]]) -> VoxelMap {
    let mut map = VoxelMap::new(MapConfig::default()).expect("the default map configuration is valid");
    for (v, n) in vs.iter().zip(ns) {
        let slot = map.block_slot(block_of(*v));
        let l = local_index(*v);
        let mut add = [0u64; 8];
        add[(l >> 6) as usize] = 1 << (l & 63);
        let b = &mut map.blocks[slot];
        b.occupy(&add);
        b.get_mut(l).expect("voxel just occupied").normal = n.map(|c| (c * 32767.0) as i16);
    }
    map
}

/// A map whose voxels `vs` all have the unit normal `n`.
pub fn map_with(vs: &[VoxelIndex], n: [f32; 3]) -> VoxelMap {
    map_with_normals(vs, &vec![n; vs.len()])
}

//! Voxel look-ups that remember the last block: a query walks a region's voxels block by block
//! (selections come in block order), so a run of voxels of one block costs one hash probe and
//! one rank table instead of a probe and up to eight popcounts each.

use crate::block::{block_of, local_index, Block, BlockIndex, VoxelIndex};
use crate::map::VoxelMap;
use crate::voxel::Voxel;

/// A cursor over a map's voxels that caches the block of the last look-up and, per word of its
/// occupancy mask, the number of voxels before that word.
pub struct VoxelLookup<'a> {
    map: &'a VoxelMap,
    /// The cached block's index (meaningful once `loaded`).
    key: BlockIndex,
    loaded: bool,
    block: Option<&'a Block>,
    /// Occupied voxels in the words before each word of the cached block's mask.
    before: [u32; 8],
}

impl<'a> VoxelLookup<'a> {
    /// A cursor over `map` (no block cached yet).
    pub fn new(map: &'a VoxelMap) -> Self {
        VoxelLookup { map, key: [0; 3], loaded: false, block: None, before: [0; 8] }
    }

    /// The voxel at `v`, if occupied (as [`VoxelMap::voxel`]).
    #[inline]
    pub fn get(&mut self, v: VoxelIndex) -> Option<&'a Voxel> {
        let b = block_of(v);
        if !self.loaded || b != self.key {
            self.load(b);
        }
        let block = self.block?;
        let l = local_index(v);
        let (w, bit) = ((l >> 6) as usize, l & 63);
        let m = block.mask[w];
        if m >> bit & 1 == 0 {
            return None;
        }
        let rank = self.before[w] + (m & ((1u64 << bit) - 1)).count_ones();
        block.voxels.get(rank as usize)
    }

    /// The occupancy mask of block `b`, if allocated (see [`crate::block::Block::mask`]).
    #[inline]
    pub fn mask(&mut self, b: BlockIndex) -> Option<&'a [u64; 8]> {
        if !self.loaded || b != self.key {
            self.load(b);
        }
        self.block.map(|block| &block.mask)
    }

    /// Caches block `b` (kept out of line: it runs once a block).
    #[inline(never)]
    fn load(&mut self, b: BlockIndex) {
        self.key = b;
        self.loaded = true;
        self.block = self.map.block(b);
        if let Some(block) = self.block {
            let mut n = 0;
            for (w, m) in block.mask.iter().enumerate() {
                self.before[w] = n;
                n += m.count_ones();
            }
        }
    }
}

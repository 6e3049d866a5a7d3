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
    /// Blocks looked up before the cached one, most recent first (a column walk that steps into
    /// the next block and back, as the area's crossings do, finds it here instead of reloading).
    recent: [Recent<'a>; RECENT],
}

/// How many earlier blocks [`VoxelLookup`] keeps besides the cached one.
const RECENT: usize = 3;

/// An earlier block of [`VoxelLookup`]: its index, the block (None if not allocated) and its
/// rank table; `loaded` false for an empty entry.
#[derive(Clone, Copy)]
struct Recent<'a> {
    key: BlockIndex,
    loaded: bool,
    block: Option<&'a Block>,
    before: [u32; 8],
}

impl<'a> VoxelLookup<'a> {
    /// A cursor over `map` (no block cached yet).
    pub fn new(map: &'a VoxelMap) -> Self {
        let empty = Recent { key: [0; 3], loaded: false, block: None, before: [0; 8] };
        VoxelLookup { map, key: [0; 3], loaded: false, block: None, before: [0; 8], recent: [empty; RECENT] }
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
        // The cached block moves to the front of the recent ones; `b` comes from them if there.
        let current = Recent { key: self.key, loaded: self.loaded, block: self.block, before: self.before };
        let hit = self.recent.iter().position(|r| r.loaded && r.key == b);
        let last = hit.unwrap_or(RECENT - 1);
        let found = self.recent[last];
        self.recent.copy_within(0..last, 1);
        self.recent[0] = current;
        if hit.is_some() {
            (self.key, self.loaded, self.block, self.before) = (found.key, true, found.block, found.before);
            return;
        }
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

//! A block of 8^3 voxels (voxblox style), stored sparsely: an occupancy bit mask and the occupied
//! voxels in local-index order, so an empty voxel costs one bit.

use crate::voxel::Voxel;

/// Voxels per block edge.
pub const BLOCK_EDGE: i32 = 8;
/// log2 of [`BLOCK_EDGE`].
pub const BLOCK_SHIFT: i32 = 3;
/// Voxels per block.
pub const BLOCK_VOXELS: usize = 512;

/// Integer coordinates of a block (voxel coordinates divided by 8, rounded down).
pub type BlockIndex = [i32; 3];
/// Integer coordinates of a voxel in the map's grid: voxel `v` spans `[v, v+1) * voxel_size` metres.
pub type VoxelIndex = [i32; 3];

/// Local index (0..512) of voxel `v` inside its block: x + 8 y + 64 z.
#[inline]
pub fn local_index(v: VoxelIndex) -> u16 {
    ((v[0] & 7) | ((v[1] & 7) << 3) | ((v[2] & 7) << 6)) as u16
}

/// The block containing voxel `v`.
#[inline]
pub fn block_of(v: VoxelIndex) -> BlockIndex {
    [v[0] >> BLOCK_SHIFT, v[1] >> BLOCK_SHIFT, v[2] >> BLOCK_SHIFT]
}

/// The voxel at `local` inside block `b`.
#[inline]
pub fn voxel_of(b: BlockIndex, local: u16) -> VoxelIndex {
    let l = local as i32;
    [(b[0] << BLOCK_SHIFT) | (l & 7), (b[1] << BLOCK_SHIFT) | ((l >> 3) & 7), (b[2] << BLOCK_SHIFT) | ((l >> 6) & 7)]
}

/// One block: which of its 512 voxels are occupied, and their statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    pub(crate) mask: [u64; 8],
    pub(crate) voxels: Box<[Voxel]>,
}

impl Block {
    /// A block from its occupancy mask and voxels (as many as bits set, in local-index order);
    /// None if the counts disagree.
    pub fn from_parts(mask: [u64; 8], voxels: Vec<Voxel>) -> Option<Block> {
        let n: u32 = mask.iter().map(|w| w.count_ones()).sum();
        (n as usize == voxels.len()).then(|| Block { mask, voxels: voxels.into_boxed_slice() })
    }

    /// The occupancy mask (bit `l` set when the voxel with local index `l` is occupied).
    pub fn mask(&self) -> &[u64; 8] {
        &self.mask
    }

    /// Occupied voxels in local-index order.
    pub fn voxels(&self) -> &[Voxel] {
        &self.voxels
    }

    /// Number of occupied voxels.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// Whether no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Whether the voxel with local index `local` is occupied.
    #[inline]
    pub fn contains(&self, local: u16) -> bool {
        self.mask[(local >> 6) as usize] >> (local & 63) & 1 == 1
    }

    /// Position of local voxel `local` in [`Block::voxels`] if it were occupied (bits set before it).
    #[inline]
    fn rank(&self, local: u16) -> usize {
        let w = (local >> 6) as usize;
        let before: u32 = self.mask[..w].iter().map(|m| m.count_ones()).sum();
        let bit = local & 63;
        let partial = if bit == 0 { 0 } else { (self.mask[w] & ((1u64 << bit) - 1)).count_ones() };
        (before + partial) as usize
    }

    /// The voxel with local index `local`, if occupied.
    #[inline]
    pub fn get(&self, local: u16) -> Option<&Voxel> {
        if self.contains(local) {
            self.voxels.get(self.rank(local))
        } else {
            None
        }
    }

    /// Mutable access to an occupied voxel.
    #[inline]
    pub fn get_mut(&mut self, local: u16) -> Option<&mut Voxel> {
        if self.contains(local) {
            let r = self.rank(local);
            self.voxels.get_mut(r)
        } else {
            None
        }
    }

    /// Occupied voxels with their local indices, in order.
    pub fn iter(&self) -> impl Iterator<Item = (u16, &Voxel)> + '_ {
        MaskIter::new(self.mask).zip(self.voxels.iter())
    }

    /// Marks every local index in `add` occupied (new voxels start empty), allocating exactly
    /// once and exactly what is needed.
    pub fn occupy(&mut self, add: &[u64; 8]) {
        let mut new_mask = self.mask;
        let mut fresh = 0u32;
        for w in 0..8 {
            fresh += (add[w] & !self.mask[w]).count_ones();
            new_mask[w] |= add[w];
        }
        if fresh == 0 {
            return;
        }
        let mut voxels = Vec::with_capacity(self.voxels.len() + fresh as usize);
        let mut old = self.voxels.iter();
        for l in MaskIter::new(new_mask) {
            if self.contains(l) {
                if let Some(v) = old.next() {
                    voxels.push(*v);
                }
            } else {
                voxels.push(Voxel::default());
            }
        }
        self.mask = new_mask;
        self.voxels = voxels.into_boxed_slice();
    }
}

/// Iterates the set bits of a 512-bit mask as local indices, in order.
pub struct MaskIter {
    mask: [u64; 8],
    word: usize,
}

impl MaskIter {
    /// An iterator over the set bits of `mask`.
    pub fn new(mask: [u64; 8]) -> Self {
        MaskIter { mask, word: 0 }
    }
}

impl Iterator for MaskIter {
    type Item = u16;
    #[inline]
    fn next(&mut self) -> Option<u16> {
        while self.word < 8 {
            let m = self.mask[self.word];
            if m != 0 {
                let bit = m.trailing_zeros();
                self.mask[self.word] = m & (m - 1);
                return Some((self.word as u16) << 6 | bit as u16);
            }
            self.word += 1;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn occupy_keeps_old_voxels_in_place() {
        let mut b = Block::default();
        let mut add = [0u64; 8];
        add[0] = 1 << 5;
        add[3] = 1 << 1;
        b.occupy(&add);
        b.get_mut(5).unwrap().hits = 7;
        b.get_mut(193).unwrap().hits = 9;
        let mut add2 = [0u64; 8];
        add2[0] = 1;
        add2[7] = 1 << 63;
        b.occupy(&add2);
        assert_eq!(b.len(), 4);
        assert_eq!(b.get(5).unwrap().hits, 7);
        assert_eq!(b.get(193).unwrap().hits, 9);
        assert_eq!(b.get(0).unwrap().hits, 0);
        assert!(b.get(1).is_none());
        let order: Vec<u16> = b.iter().map(|(l, _)| l).collect();
        assert_eq!(order, vec![0, 5, 193, 511]);
    }

    #[test]
    fn voxel_block_local_round_trip() {
        for v in [[0, 0, 0], [-1, -9, 17], [123, -456, 7]] {
            assert_eq!(voxel_of(block_of(v), local_index(v)), v);
        }
    }
}

//! Integer voxel coordinates and the cheap spatial hash (Teschner et al. 2003, as KISS-ICP)
//! that the voxel grids of the odometry use instead of SipHash.

use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Vector3;

/// Integer coordinates of a voxel: `floor(p / voxel_size)` per axis.
pub type VoxelKey = [i32; 3];

/// The voxel holding point `p` (metres) for a voxel edge of `1 / inv_size` metres.
#[inline]
pub fn voxel_key(p: &Vector3<f32>, inv_size: f32) -> VoxelKey {
    [(p.x * inv_size).floor() as i32, (p.y * inv_size).floor() as i32, (p.z * inv_size).floor() as i32]
}

/// Hasher for [`VoxelKey`]s: xor of the coordinates times three large primes.
#[derive(Debug, Default, Clone, Copy)]
pub struct VoxelHasher {
    state: u64,
    lane: u64,
}

const PRIMES: [u64; 3] = [73_856_093, 19_349_669, 83_492_791];

impl Hasher for VoxelHasher {
    #[inline]
    fn finish(&self) -> u64 {
        // Spread the low bits over the word (hashbrown uses the top 7 bits as tags).
        self.state.wrapping_mul(0x9E37_79B9_7F4A_7C15)
    }

    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.state = (self.state ^ b as u64).wrapping_mul(0x100_0000_01B3);
        }
    }

    #[inline]
    fn write_i32(&mut self, i: i32) {
        let p = PRIMES[(self.lane % 3) as usize];
        self.state ^= (i as u32 as u64).wrapping_mul(p);
        self.lane += 1;
    }

    #[inline]
    fn write_usize(&mut self, _: usize) {
        // Array length prefix: constant, ignored.
    }
}

/// `BuildHasher` of [`VoxelHasher`].
pub type VoxelBuildHasher = BuildHasherDefault<VoxelHasher>;

/// A hash map keyed by voxel.
pub type VoxelHashMap<V> = std::collections::HashMap<VoxelKey, V, VoxelBuildHasher>;

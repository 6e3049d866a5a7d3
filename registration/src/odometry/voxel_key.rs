//! Integer voxel coordinates and the cheap spatial hash (Teschner et al. 2003, as KISS-ICP)
//! that the voxel grids of the odometry use instead of SipHash.

use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Vector3;

/// Integer coordinates of a voxel: `floor(p / voxel_size)` per axis.
pub type VoxelKey = [i32; 3];

/// The voxel holding point `p` (metres) for a voxel edge of `1 / inv_size` metres.
#[inline]
pub fn voxel_key(p: &Vector3<f32>, inv_size: f32) -> VoxelKey {
    [floor_i32(p.x * inv_size), floor_i32(p.y * inv_size), floor_i32(p.z * inv_size)]
}

/// `x.floor() as i32` without the libm call that `floor` is on baseline x86-64 (no SSE4.1):
/// truncate, then step down where truncation went up. Equal for every f32, NaN and
/// out-of-range values included (0 and saturation, as `as` casts).
#[inline]
pub fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::{BuildHasher, Hash};

    #[test]
    fn keys_hash_word_by_word_and_neighbours_differ() {
        let h = |k: VoxelKey| {
            let mut s = VoxelBuildHasher::default().build_hasher();
            k.hash(&mut s);
            s.finish()
        };
        let mut expected = VoxelHasher::default();
        for c in [3, -7, 11] {
            expected.write_i32(c);
        }
        assert_eq!(h([3, -7, 11]), expected.finish());
        let mut seen = std::collections::HashSet::new();
        for x in -2..=2 {
            for y in -2..=2 {
                for z in -2..=2 {
                    assert!(seen.insert(h([x, y, z])), "collision at {x} {y} {z}");
                }
            }
        }
    }

    #[test]
    fn floor_i32_equals_floor_as_i32() {
        let special = [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5e9,
            -2.5e9,
            2147483520.0,
            -2147483648.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            8388607.5,
            -8388607.5,
            16777217.0,
        ];
        for x in special {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
        // Every 997th bit pattern: all signs, exponents and fraction patterns.
        let mut bits = 0u32;
        while let Some(next) = bits.checked_add(997) {
            let x = f32::from_bits(bits);
            assert_eq!(floor_i32(x), x.floor() as i32, "{x:e} ({bits:#x})");
            bits = next;
        }
    }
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
        // `[i32; 3]` hashes as one 12-byte slice (std's integer `hash_slice`): the three primes
        // on the three words, as `write_i32` would do, instead of a byte-wise loop.
        if let Ok(words) = <&[u8; 12]>::try_from(bytes) {
            for w in words.chunks_exact(4) {
                self.write_i32(i32::from_le_bytes([w[0], w[1], w[2], w[3]]));
            }
            return;
        }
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

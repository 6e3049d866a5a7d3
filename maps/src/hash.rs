//! A fast, deterministic hasher for block indices (the std SipHash is several times slower on
//! the integration hot path, and block keys are not attacker-controlled).

use std::hash::{BuildHasherDefault, Hasher};

/// Multiply-rotate hasher (FxHash style) for small integer keys.
#[derive(Debug, Default, Clone, Copy)]
pub struct KeyHasher(u64);

const K: u64 = 0xf135_7aea_2e62_a9c5;

impl Hasher for KeyHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0.rotate_left(26)
    }
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        // Four bytes a round (an index array such as [i32; 3] arrives here as its bytes).
        let mut words = bytes.chunks_exact(4);
        for w in &mut words {
            self.write_i32(i32::from_le_bytes([w[0], w[1], w[2], w[3]]));
        }
        for b in words.remainder() {
            self.0 = (self.0 ^ *b as u64).wrapping_mul(K);
        }
    }
    #[inline]
    fn write_i32(&mut self, i: i32) {
        self.0 = (self.0 ^ i as u32 as u64).wrapping_add(0x9E37_79B9).wrapping_mul(K);
    }
    #[inline]
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0 ^ i).wrapping_mul(K);
    }
    #[inline]
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
}

/// A `HashMap` keyed by block or voxel indices.
pub type KeyMap<K, V> = std::collections::HashMap<K, V, BuildHasherDefault<KeyHasher>>;

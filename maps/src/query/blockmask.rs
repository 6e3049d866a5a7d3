//! Bit operations on a block's 512-bit voxel mask (bit `x + 8 y + 64 z`: one u64 per z slice,
//! one byte per y row), so that queries work on a whole block at once instead of voxel by
//! voxel: the voxels of a neighbouring block that touch a mask, and a mask's connected parts.

/// A block's voxel mask.
pub type Mask = [u64; 8];

/// The bits with x = 0 in a slice.
const X0: u64 = 0x0101_0101_0101_0101;
/// The bits with x = 7 in a slice.
const X7: u64 = 0x8080_8080_8080_8080;

/// Whether no bit is set.
#[inline]
pub fn is_empty(m: &Mask) -> bool {
    m.iter().all(|w| *w == 0)
}

/// Bitwise and.
#[inline]
pub fn and(a: &Mask, b: &Mask) -> Mask {
    std::array::from_fn(|z| a[z] & b[z])
}

/// Bitwise or.
#[inline]
pub fn or(a: &Mask, b: &Mask) -> Mask {
    std::array::from_fn(|z| a[z] | b[z])
}

/// Bits of `a` not in `b`.
#[inline]
pub fn and_not(a: &Mask, b: &Mask) -> Mask {
    std::array::from_fn(|z| a[z] & !b[z])
}

/// One slice moved along x into the block `d` (-1, 0, 1) blocks away: for 0, the slice grown
/// by one voxel either way; for 1 or -1, the slice's face voxels next to that block, placed at
/// the voxels they touch there.
#[inline]
fn along_x(m: u64, d: i32) -> u64 {
    match d {
        0 => m | (m << 1) & !X0 | (m >> 1) & !X7,
        1 => (m & X7) >> 7,
        _ => (m & X0) << 7,
    }
}

/// The same along y (rows of 8 bits).
#[inline]
fn along_y(m: u64, d: i32) -> u64 {
    match d {
        0 => m | m << 8 | m >> 8,
        1 => m >> 56,
        _ => m << 56,
    }
}

/// The voxels of the block `d` blocks away (each component -1, 0 or 1; `[0, 0, 0]` is the
/// block itself) that touch a voxel of `m` (26-neighbourhood, a voxel touching itself), as a
/// mask of that block.
pub fn touching(m: &Mask, d: [i32; 3]) -> Mask {
    let w: Mask = std::array::from_fn(|z| along_y(along_x(m[z], d[0]), d[1]));
    let mut out = [0u64; 8];
    match d[2] {
        0 => {
            for z in 0..8 {
                let below = if z > 0 { w[z - 1] } else { 0 };
                let above = if z < 7 { w[z + 1] } else { 0 };
                out[z] = w[z] | below | above;
            }
        }
        1 => out[0] = w[7],
        _ => out[7] = w[0],
    }
    out
}

/// The 26-connected parts of `m`, each as a mask, in the order of their lowest bit.
pub fn components(m: &Mask, out: &mut Vec<Mask>) {
    let mut rest = *m;
    while let Some(z) = rest.iter().position(|w| *w != 0) {
        let mut part = [0u64; 8];
        part[z] = rest[z] & rest[z].wrapping_neg();
        loop {
            let grown = and(&touching(&part, [0, 0, 0]), &rest);
            if grown == part {
                break;
            }
            part = grown;
        }
        rest = and_not(&rest, &part);
        out.push(part);
    }
}

/// `m` moved `d` (1 or 2) voxels up along axis `k` inside the block (bits leaving it dropped).
#[inline]
pub fn shift_up(m: &Mask, k: usize, d: u32) -> Mask {
    match k {
        0 => {
            let keep = if d == 1 { !X0 } else { !(X0 | X0 << 1) };
            std::array::from_fn(|z| (m[z] << d) & keep)
        }
        1 => std::array::from_fn(|z| m[z] << (8 * d)),
        _ => std::array::from_fn(|z| if z >= d as usize { m[z - d as usize] } else { 0 }),
    }
}

/// Every voxel of each column along axis `k` that holds a bit of `m`.
#[inline]
pub fn columns_of(m: &Mask, k: usize) -> Mask {
    match k {
        0 => std::array::from_fn(|z| {
            // Each byte (a row along x) to 0xff when any of its bits is set.
            let mut t = m[z];
            t |= (t >> 1) & 0x7f7f_7f7f_7f7f_7f7f;
            t |= (t >> 2) & 0x3f3f_3f3f_3f3f_3f3f;
            t |= (t >> 4) & 0x0f0f_0f0f_0f0f_0f0f;
            (t & X0) * 0xff
        }),
        1 => std::array::from_fn(|z| {
            // The bytes (rows along y) of a slice or-ed together, then repeated.
            let mut t = m[z];
            t |= t >> 32;
            t |= t >> 16;
            t |= t >> 8;
            (t & 0xff) * X0
        }),
        _ => [m.iter().fold(0, |a, w| a | w); 8],
    }
}

/// The voxels within two of either end of the block along axis `k` (positions 0, 1, 6, 7).
#[inline]
pub fn ends(k: usize) -> Mask {
    match k {
        0 => [0xc3c3_c3c3_c3c3_c3c3; 8],
        1 => [0xffff_0000_0000_ffff; 8],
        _ => [u64::MAX, u64::MAX, 0, 0, 0, 0, u64::MAX, u64::MAX],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bit(x: i32, y: i32, z: i32) -> (usize, u64) {
        (z as usize, 1u64 << (x + 8 * y))
    }

    fn set(v: &[[i32; 3]]) -> Mask {
        let mut m = [0u64; 8];
        for p in v {
            let (z, b) = bit(p[0], p[1], p[2]);
            m[z] |= b;
        }
        m
    }

    /// The same as [`touching`], voxel by voxel.
    fn touching_slow(m: &Mask, d: [i32; 3]) -> Mask {
        let mut out = [0u64; 8];
        for z in 0..8 {
            for y in 0..8 {
                for x in 0..8 {
                    // Voxel (x, y, z) of the other block, in this block's frame.
                    let q = [x + 8 * d[0], y + 8 * d[1], z + 8 * d[2]];
                    let near = (-1..=1).any(|a: i32| {
                        (-1..=1).any(|b: i32| {
                            (-1..=1).any(|c: i32| {
                                let p = [q[0] + a, q[1] + b, q[2] + c];
                                p.iter().all(|k| (0..8).contains(k)) && {
                                    let (w, bb) = bit(p[0], p[1], p[2]);
                                    m[w] & bb != 0
                                }
                            })
                        })
                    });
                    if near {
                        let (w, bb) = bit(x, y, z);
                        out[w] |= bb;
                    }
                }
            }
        }
        out
    }

    #[test]
    fn touching_matches_the_voxel_by_voxel_definition() {
        let mut seed = 7u64;
        for _ in 0..20 {
            let mut m = [0u64; 8];
            for w in m.iter_mut() {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                // Sparse masks, so that faces are partly set.
                *w = seed & (seed >> 7) & (seed >> 13);
            }
            for k in 0..27i32 {
                let d = [k % 3 - 1, k / 3 % 3 - 1, k / 9 - 1];
                assert_eq!(touching(&m, d), touching_slow(&m, d), "offset {d:?}");
            }
        }
    }

    #[test]
    fn column_operations_match_their_voxel_by_voxel_definitions() {
        let get = |m: &Mask, p: [i32; 3]| {
            let (z, b) = bit(p[0], p[1], p[2]);
            m[z] & b != 0
        };
        let mut seed = 3u64;
        for _ in 0..20 {
            let mut m = [0u64; 8];
            for w in m.iter_mut() {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                *w = seed & (seed >> 9) & (seed >> 17) & (seed >> 23);
            }
            for k in 0..3 {
                let (cols, end) = (columns_of(&m, k), ends(k));
                let up = [shift_up(&m, k, 1), shift_up(&m, k, 2)];
                for z in 0..8 {
                    for y in 0..8 {
                        for x in 0..8 {
                            let p = [x, y, z];
                            let along = |q: i32| {
                                let mut r = p;
                                r[k] = q;
                                r
                            };
                            assert_eq!(get(&cols, p), (0..8).any(|q| get(&m, along(q))), "columns, axis {k}");
                            assert_eq!(get(&end, p), [0, 1, 6, 7].contains(&p[k]), "ends, axis {k}");
                            for d in 1..=2 {
                                let want = p[k] >= d && get(&m, along(p[k] - d));
                                assert_eq!(get(&up[d as usize - 1], p), want, "shift {d}, axis {k}");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn components_split_at_gaps_and_join_diagonally() {
        // Two voxels touching diagonally, and one two voxels away.
        let m = set(&[[0, 0, 0], [1, 1, 1], [5, 1, 1]]);
        let mut parts = Vec::new();
        components(&m, &mut parts);
        assert_eq!(parts, vec![set(&[[0, 0, 0], [1, 1, 1]]), set(&[[5, 1, 1]])]);
        // A full block is one part.
        parts.clear();
        components(&[u64::MAX; 8], &mut parts);
        assert_eq!(parts, vec![[u64::MAX; 8]]);
    }
}

//! Exact, inlined replacements for `floor` and `round` to integers on the integration hot path:
//! without SSE4.1 the std versions are libm calls, and `as i32` is a saturating conversion with
//! NaN and range fix-ups. Below 2^21 in magnitude, adding 1.5 * 2^23 rounds an f32 to an integer
//! held in its low mantissa bits; larger inputs (and NaN) take the std path. Rounding needs
//! only one truncating conversion, since `x - trunc(x)` is exact.

/// 1.5 * 2^23: adding it to an f32 of magnitude below 2^21 rounds it to an integer (sum stays in [2^23, 2^24)).
const ROUND_MAGIC: f32 = 12_582_912.0;
/// The bits of 1.0f32.
const ONE_BITS: u32 = 0x3F80_0000;
/// Magnitude below which the rounding trick is exact.
const FAST_LIMIT: f32 = (1u32 << 21) as f32;

/// `x.floor() as i32`, for |x| < 2^28 (larger inputs saturate like `as`).
#[inline(always)]
pub(crate) fn floor_i32(x: f32) -> i32 {
    if x.abs() < FAST_LIMIT {
        let r = ((x + ROUND_MAGIC).to_bits() as i32).wrapping_sub(ROUND_MAGIC.to_bits() as i32);
        r - ((r as f32) > x) as i32
    } else {
        let t = x as i32;
        t - ((t as f32) > x) as i32
    }
}

/// Whether [`floor4`] is exact for `g` (every |component| below 2^21; false for NaN).
#[inline(always)]
pub(crate) fn floor4_exact(g: [f32; 4]) -> bool {
    (g[0].abs() < FAST_LIMIT) & (g[1].abs() < FAST_LIMIT) & (g[2].abs() < FAST_LIMIT) & (g[3].abs() < FAST_LIMIT)
}

/// The floor of each lane of `g` and the remainder `g - floor(g)` in [0, 1), branch free
/// (written lane by lane so it compiles to a few SIMD instructions); exact when
/// [`floor4_exact`] holds.
#[inline(always)]
pub(crate) fn floor4(g: [f32; 4]) -> ([i32; 4], [f32; 4]) {
    let mb = ROUND_MAGIC.to_bits() as i32;
    let mut i = [0i32; 4];
    let mut rem = [0f32; 4];
    for l in 0..4 {
        let m = g[l] + ROUND_MAGIC;
        let r = m - ROUND_MAGIC;
        // "Rounded up" as an all-ones mask, subtracted as the bits of 1.0 masked (r is an
        // integer below 2^21, so r - 1 is exact) rather than converted from an integer lane by
        // lane, which the compiler did through the stack.
        let down = f32::from_bits(((r > g[l]) as u32).wrapping_neg() & ONE_BITS);
        let fl = r - down;
        // fl is an integer below 2^21 in magnitude: adding the magic number is exact.
        i[l] = ((fl + ROUND_MAGIC).to_bits() as i32).wrapping_sub(mb);
        rem[l] = g[l] - fl;
    }
    (i, rem)
}

/// `x.round() as i32` (half away from zero, saturating, NaN to 0) from one truncating
/// conversion: `x - trunc(x)` is exact, so the half-way tests are too.
#[inline(always)]
pub(crate) fn round_i32(x: f32) -> i32 {
    let t = x as i32;
    let f = x - t as f32;
    if f >= 0.5 {
        t.saturating_add(1)
    } else if f <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Vec<f32> {
        let mut xs = vec![0.0f32, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 1.0, -1.0, 0.499_999_97, -0.499_999_97, 0.999_999_9, -0.999_999_9];
        xs.extend([
            2_097_151.5f32,
            -2_097_151.5,
            2_097_152.5,
            -2_097_152.5,
            4_194_303.5,
            -4_194_303.5,
            4_194_304.0,
            -4_194_305.0,
            1.0e7,
            -1.0e7,
            2.6e8,
            -2.6e8,
            123.456,
            -123.456,
            1e-30,
            -1e-30,
        ]);
        xs.extend([f32::INFINITY, f32::NEG_INFINITY, 3.0e38, -3.0e38]);
        let mut x = -5000.0f32;
        while x < 5000.0 {
            xs.push(x);
            x += 0.013_7;
        }
        xs
    }

    #[test]
    fn floor_and_round_match_std() {
        for x in samples() {
            if x.abs() < 2.0e8 {
                assert_eq!(floor_i32(x), x.floor() as i32, "floor_i32({x})");
            }
            assert_eq!(round_i32(x), x.round() as i32, "round_i32({x})");
        }
        assert_eq!(round_i32(f32::NAN), 0);
        for x in [2_147_483_520.0f32, 2_147_483_648.0, -2_147_483_648.0, -2_147_483_904.0, 32_766.5, -32_766.5, 1.0e10, -1.0e10] {
            assert_eq!(round_i32(x), x.round() as i32, "round_i32({x})");
        }
        let xs = samples();
        for w in xs.windows(3) {
            let g = [w[0], w[1], w[2], 0.0];
            if floor4_exact(g) {
                let (i, o) = floor4(g);
                for k in 0..3 {
                    assert_eq!(i[k], g[k].floor() as i32, "floor4({g:?})[{k}]");
                    assert_eq!(o[k], g[k] - g[k].floor(), "floor4({g:?}) remainder [{k}]");
                }
            }
        }
    }
}

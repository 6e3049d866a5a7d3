//! Eight f16 values to f32 and back, as `Voxel::update` converts its five f16 fields: through
//! the `half` crate's slice conversions (which test for F16C at every call and convert f32 to
//! f16 out of line), or with one F16C instruction each way inside code compiled for it. Both
//! round to nearest, ties to even, so the bits are the same either way (tested below).

use half::f16;
use half::slice::HalfFloatSliceExt;

/// Converts eight f16 values to f32 and eight f32 values to f16 (round to nearest, ties to even).
pub trait Half8: Copy {
    /// The eight values as f32 (exact).
    fn to_f32(self, h: &[f16; 8]) -> [f32; 8];
    /// The eight values rounded to f16.
    fn to_f16(self, f: &[f32; 8]) -> [f16; 8];
}

/// The `half` crate's slice conversions: any CPU.
#[derive(Debug, Clone, Copy, Default)]
pub struct SoftHalf;

impl Half8 for SoftHalf {
    #[inline(always)]
    fn to_f32(self, h: &[f16; 8]) -> [f32; 8] {
        let mut f = [0f32; 8];
        h.convert_to_f32_slice(&mut f);
        f
    }

    #[inline(always)]
    fn to_f16(self, f: &[f32; 8]) -> [f16; 8] {
        let mut h = [f16::ZERO; 8];
        h.convert_from_f32_slice(f);
        h
    }
}

/// The F16C instructions: a value of this type exists only where the CPU has them
/// ([`F16c::detect`]; never on other architectures). Inlined into code compiled with `f16c`
/// enabled, each conversion is one instruction.
#[derive(Debug, Clone, Copy)]
pub struct F16c {
    _detected: (),
}

impl F16c {
    /// Some when this CPU has F16C (None off x86-64).
    pub fn detect() -> Option<F16c> {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("f16c") {
            return Some(F16c { _detected: () });
        }
        None
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "f16c")]
#[inline]
fn f16c_to_f32(h: &[f16; 8]) -> [f32; 8] {
    use std::arch::x86_64::*;
    let bits = h.map(f16::to_bits);
    let mut f = [0f32; 8];
    #[allow(unsafe_code)]
    // SAFETY: `bits` is eight u16 (16 bytes) and `f` eight f32 (32 bytes); unaligned load and store.
    unsafe {
        _mm256_storeu_ps(f.as_mut_ptr(), _mm256_cvtph_ps(_mm_loadu_si128(bits.as_ptr().cast())))
    };
    f
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "f16c")]
#[inline]
fn f16c_to_f16(f: &[f32; 8]) -> [f16; 8] {
    use std::arch::x86_64::*;
    let mut bits = [0u16; 8];
    #[allow(unsafe_code)]
    // SAFETY: `f` is eight f32 (32 bytes) and `bits` eight u16 (16 bytes); unaligned load and store.
    unsafe {
        _mm_storeu_si128(bits.as_mut_ptr().cast(), _mm256_cvtps_ph::<_MM_FROUND_TO_NEAREST_INT>(_mm256_loadu_ps(f.as_ptr())))
    };
    bits.map(f16::from_bits)
}

#[cfg(target_arch = "x86_64")]
impl Half8 for F16c {
    #[inline(always)]
    fn to_f32(self, h: &[f16; 8]) -> [f32; 8] {
        #[allow(unsafe_code)]
        // SAFETY: an `F16c` is only made by `F16c::detect`, which has found F16C on this CPU.
        unsafe {
            f16c_to_f32(h)
        }
    }

    #[inline(always)]
    fn to_f16(self, f: &[f32; 8]) -> [f16; 8] {
        #[allow(unsafe_code)]
        // SAFETY: as in `to_f32`.
        unsafe {
            f16c_to_f16(f)
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
impl Half8 for F16c {
    // Never called: `F16c::detect` makes no value off x86-64.
    #[inline(always)]
    fn to_f32(self, h: &[f16; 8]) -> [f32; 8] {
        SoftHalf.to_f32(h)
    }

    #[inline(always)]
    fn to_f16(self, f: &[f32; 8]) -> [f16; 8] {
        SoftHalf.to_f16(f)
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn f16c_and_the_half_crate_give_the_same_bits() {
        let Some(hw) = F16c::detect() else { return };
        // Every f16 bit pattern (NaNs included) to f32.
        for base in (0..=u16::MAX).step_by(8) {
            let h: [f16; 8] = std::array::from_fn(|i| f16::from_bits(base.wrapping_add(i as u16)));
            let (a, b) = (hw.to_f32(&h), SoftHalf.to_f32(&h));
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "{h:?}");
        }
        // f32 to f16 around every f16 (the halfway points, either side), plus specials.
        let mut xs = vec![
            0.0f32,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            65504.0,
            65520.0,
            1e-8,
            -1e-8,
            3.0e38,
            f32::MIN_POSITIVE,
        ];
        for b in 0..=u16::MAX {
            let x = f16::from_bits(b).to_f32();
            if x.is_finite() {
                let next = f16::from_bits(b.wrapping_add(1)).to_f32();
                let mid = (x + next) * 0.5;
                xs.extend([x, mid, f32::from_bits(mid.to_bits() + 1), f32::from_bits(mid.to_bits().wrapping_sub(1))]);
            }
        }
        for c in xs.chunks(8) {
            let mut f = [0f32; 8];
            f[..c.len()].copy_from_slice(c);
            let (a, b) = (hw.to_f16(&f), SoftHalf.to_f16(&f));
            assert_eq!(a.map(f16::to_bits), b.map(f16::to_bits), "{f:?}");
        }
    }
}

//! Which of a point's observations the integrator counts: its normal only when it is finite,
//! its thermal and UV observations only when their value is finite and the RGB camera's ray
//! meets the surface within the map's incidence limits. The tests run in their own pass over a
//! chunk, four points at a time (SSE2 on x86-64), so the per-point summing loop needs neither
//! the positions nor the tests' branches; the result is the point's flags with the bits of the
//! observations that do not count cleared.

use registration::flags;

/// The incidence limits of [`crate::MapConfig`] as squared cosines: a point with a usable
/// normal `n` at `p` (RGB frame) is seen at more than the limit when `(n . p)^2 < cos2 |p|^2`
/// (no root, no division; 0 when the limit is 90 degrees, so nothing is dropped).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Glance {
    /// Squared cosine of the UV limit.
    pub uv_cos2: f32,
    /// Squared cosine of the thermal limit.
    pub thermal_cos2: f32,
}

impl Glance {
    /// The squared cosines of the thermal and UV incidence limits, degrees.
    pub fn new(max_thermal_incidence_deg: f32, max_uv_incidence_deg: f32) -> Glance {
        Glance { uv_cos2: cos2(max_uv_incidence_deg), thermal_cos2: cos2(max_thermal_incidence_deg) }
    }
}

/// cos^2 of an incidence limit in degrees (exactly 0 at 90 degrees and above).
fn cos2(deg: f32) -> f32 {
    if deg >= 90.0 {
        0.0
    } else {
        let c = (deg as f64).to_radians().cos();
        (c * c) as f32
    }
}

/// The cloud fields of one chunk that decide which observations count (all the same length).
pub(crate) struct PointTests<'a> {
    /// The cloud's flags.
    pub flags: &'a [u8],
    /// Positions, RGB camera frame, metres.
    pub position: &'a [[f32; 3]],
    /// Unit normals, RGB camera frame.
    pub normal: &'a [[f32; 3]],
    /// Temperatures, kelvin.
    pub temperature: &'a [f32],
    /// UV scores.
    pub uv_score: &'a [f32],
}

/// Writes every point's usable flags into `out` (as many points as `out` and the fields hold):
/// its flags with HAS_NORMAL cleared unless its normal is finite, SEEN_THERMAL and HOT cleared
/// unless its temperature is finite and it was seen within the thermal limit, SEEN_UV and
/// UV_HIGHLIGHT cleared unless its UV score is finite and it was seen within the UV limit (a
/// point without a usable normal is never glancing).
pub(crate) fn usable_flags(f: &PointTests, glance: Glance, out: &mut [u8]) {
    let len =
        [out.len(), f.flags.len(), f.position.len(), f.normal.len(), f.temperature.len(), f.uv_score.len()].into_iter().min().unwrap_or(0);
    // SAFETY: SSE2 is part of the x86-64 baseline, so every x86-64 CPU has it.
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    let done = unsafe { sse2::usable_flags(f, glance, &mut out[..len]) };
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    for k in done..len {
        out[k] = usable_point(f.flags[k], f.position[k], f.normal[k], f.temperature[k], f.uv_score[k], glance);
    }
}

/// [`usable_flags`] of one point.
#[inline(always)]
#[allow(clippy::eq_op)] // `x - x` on purpose: 0 for a finite x, NaN for an infinite or NaN one.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a < b)` on purpose: a NaN product is not glancing.
fn usable_point(fl: u8, p: [f32; 3], n: [f32; 3], t: f32, sc: f32, glance: Glance) -> u8 {
    // x - x is 0 for a finite x and NaN otherwise: one test for "all three finite".
    let has_normal = fl & flags::HAS_NORMAL != 0 && (n[0] - n[0]) + (n[1] - n[1]) + (n[2] - n[2]) == 0.0;
    // (n . p)^2 and |p|^2 for the incidence tests; a point without a normal is never glancing.
    let (dot2, range2) = if has_normal {
        let d = n[0] * p[0] + n[1] * p[1] + n[2] * p[2];
        (d * d, p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    } else {
        (0.0, 0.0)
    };
    let thermal = t.is_finite() && !(dot2 < glance.thermal_cos2 * range2);
    let uv = sc.is_finite() && !(dot2 < glance.uv_cos2 * range2);
    let mut drop = 0;
    if !has_normal {
        drop |= flags::HAS_NORMAL;
    }
    if !thermal {
        drop |= flags::SEEN_THERMAL | flags::HOT;
    }
    if !uv {
        drop |= flags::SEEN_UV | flags::UV_HIGHLIGHT;
    }
    fl & !drop
}

/// The four-point version (SSE2 is part of x86-64, so no runtime test is needed). Every lane
/// does what [`usable_point`] does, in the same order of f32 operations, so the results agree
/// bit for bit (tested below).
#[cfg(target_arch = "x86_64")]
mod sse2 {
    use std::arch::x86_64::*;

    use super::{flags, Glance, PointTests};

    /// Three points' worth of `[f32; 3]` (four points) as x, y and z lanes.
    #[target_feature(enable = "sse2")]
    #[inline]
    fn lanes(v: &[[f32; 3]; 4]) -> [__m128; 3] {
        // a = x0 y0 z0 x1, b = y1 z1 x2 y2, c = z2 x3 y3 z3
        let a = _mm_setr_ps(v[0][0], v[0][1], v[0][2], v[1][0]);
        let b = _mm_setr_ps(v[1][1], v[1][2], v[2][0], v[2][1]);
        let c = _mm_setr_ps(v[2][2], v[3][0], v[3][1], v[3][2]);
        let t1 = _mm_shuffle_ps::<0b10_01_11_10>(b, c); // x2 y2 x3 y3
        let t2 = _mm_shuffle_ps::<0b01_00_10_01>(a, b); // y0 z0 y1 z1
        let x = _mm_shuffle_ps::<0b10_00_11_00>(a, t1);
        let y = _mm_shuffle_ps::<0b11_01_10_00>(t2, t1);
        let z = _mm_shuffle_ps::<0b11_00_11_01>(t2, c);
        [x, y, z]
    }

    /// Four f32 values as one vector.
    #[target_feature(enable = "sse2")]
    #[inline]
    fn load(v: &[f32; 4]) -> __m128 {
        _mm_setr_ps(v[0], v[1], v[2], v[3])
    }

    /// Lanes where |x| < infinity (finite; false for NaN).
    #[target_feature(enable = "sse2")]
    #[inline]
    fn finite(x: __m128) -> __m128 {
        let abs = _mm_castsi128_ps(_mm_set1_epi32(0x7FFF_FFFF));
        _mm_cmplt_ps(_mm_and_ps(x, abs), _mm_set1_ps(f32::INFINITY))
    }

    /// The usable flags of the leading multiple of four points; returns how many were done.
    #[target_feature(enable = "sse2")]
    pub(super) fn usable_flags(f: &PointTests, glance: Glance, out: &mut [u8]) -> usize {
        let groups = out.len() / 4;
        let tc = _mm_set1_ps(glance.thermal_cos2);
        let uc = _mm_set1_ps(glance.uv_cos2);
        let zero = _mm_setzero_ps();
        let keep_normal = _mm_set1_epi32(flags::HAS_NORMAL as i32);
        let keep_thermal = _mm_set1_epi32((flags::SEEN_THERMAL | flags::HOT) as i32);
        let keep_uv = _mm_set1_epi32((flags::SEEN_UV | flags::UV_HIGHLIGHT) as i32);
        let keep_rest =
            _mm_set1_epi32(!(flags::HAS_NORMAL | flags::SEEN_THERMAL | flags::HOT | flags::SEEN_UV | flags::UV_HIGHLIGHT) as i32);
        for g in 0..groups {
            let r = 4 * g..4 * g + 4;
            let (Some(fl), Some(p), Some(n), Some(t), Some(sc), Some(o)) = (
                f.flags.get(r.clone()).and_then(|s| <&[u8; 4]>::try_from(s).ok()),
                f.position.get(r.clone()).and_then(|s| <&[[f32; 3]; 4]>::try_from(s).ok()),
                f.normal.get(r.clone()).and_then(|s| <&[[f32; 3]; 4]>::try_from(s).ok()),
                f.temperature.get(r.clone()).and_then(|s| <&[f32; 4]>::try_from(s).ok()),
                f.uv_score.get(r.clone()).and_then(|s| <&[f32; 4]>::try_from(s).ok()),
                out.get_mut(r),
            ) else {
                return 4 * g;
            };
            let fl4 = u32::from_le_bytes(*fl);
            // The flags as four 32-bit lanes.
            let fw = _mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(fl4 as i32), _mm_setzero_si128()), _mm_setzero_si128());
            let [px, py, pz] = lanes(p);
            let [nx, ny, nz] = lanes(n);
            let finite_n = _mm_cmpeq_ps(_mm_add_ps(_mm_add_ps(_mm_sub_ps(nx, nx), _mm_sub_ps(ny, ny)), _mm_sub_ps(nz, nz)), zero);
            let flagged = _mm_cmpeq_epi32(_mm_and_si128(fw, keep_normal), keep_normal);
            let has_normal = _mm_and_ps(finite_n, _mm_castsi128_ps(flagged));
            let d = _mm_add_ps(_mm_add_ps(_mm_mul_ps(nx, px), _mm_mul_ps(ny, py)), _mm_mul_ps(nz, pz));
            let range = _mm_add_ps(_mm_add_ps(_mm_mul_ps(px, px), _mm_mul_ps(py, py)), _mm_mul_ps(pz, pz));
            let dot2 = _mm_and_ps(_mm_mul_ps(d, d), has_normal);
            let range2 = _mm_and_ps(range, has_normal);
            let thermal = _mm_andnot_ps(_mm_cmplt_ps(dot2, _mm_mul_ps(tc, range2)), finite(load(t)));
            let uv = _mm_andnot_ps(_mm_cmplt_ps(dot2, _mm_mul_ps(uc, range2)), finite(load(sc)));
            let keep = _mm_or_si128(
                _mm_or_si128(
                    _mm_and_si128(_mm_castps_si128(has_normal), keep_normal),
                    _mm_and_si128(_mm_castps_si128(thermal), keep_thermal),
                ),
                _mm_or_si128(_mm_and_si128(_mm_castps_si128(uv), keep_uv), keep_rest),
            );
            // Lanes to bytes (each below 256: the saturating packs keep them).
            let bytes = _mm_cvtsi128_si32(_mm_packus_epi16(_mm_packs_epi32(keep, keep), _mm_setzero_si128())) as u32;
            o.copy_from_slice(&(fl4 & bytes).to_le_bytes());
        }
        4 * groups
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points covering every flag combination, finite and non-finite values and incidences on
    /// both sides of the limits.
    fn points() -> Vec<(u8, [f32; 3], [f32; 3], f32, f32)> {
        let specials = [0.0f32, -0.0, 1.0, -0.5, 0.3, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3.0e38, 1e-40];
        let mut pts = Vec::new();
        let mut z = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            z
        };
        for k in 0..20_000u32 {
            let r = next();
            let fl = (r & 0x3F) as u8;
            let pick = |bits: u64| -> f32 {
                if bits % 8 == 0 {
                    specials[(bits / 8 % specials.len() as u64) as usize]
                } else {
                    (bits % 20_001) as f32 / 10_000.0 - 1.0
                }
            };
            let r2 = next();
            let p = [pick(r2 & 0xFFFF), pick(r2 >> 16 & 0xFFFF), 0.2 + pick(r2 >> 32 & 0xFFFF).abs() * 3.0];
            let r3 = next();
            // Mostly unit normals at every angle to the ray, some special.
            let a = (k as f32) * 0.001;
            let n =
                if r3 % 16 == 0 { [pick(r3 >> 8), pick(r3 >> 24), pick(r3 >> 40)] } else { [a.sin() * 0.6, -a.cos() * 0.8, a.cos() * 0.6] };
            let r4 = next();
            pts.push((fl, p, n, pick(r4 & 0xFFFF) * 300.0, pick(r4 >> 16)));
        }
        pts
    }

    #[test]
    fn four_at_a_time_agrees_with_one_at_a_time() {
        let pts = points();
        for (t_deg, u_deg) in [(70.0, 90.0), (45.0, 80.0), (90.0, 10.0), (0.0, 0.0)] {
            let glance = Glance::new(t_deg, u_deg);
            let (fl, pos, nrm, t, sc): (Vec<u8>, Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f32>, Vec<f32>) =
                pts.iter().fold(Default::default(), |mut acc, &(f, p, n, t, s)| {
                    acc.0.push(f);
                    acc.1.push(p);
                    acc.2.push(n);
                    acc.3.push(t);
                    acc.4.push(s);
                    acc
                });
            // An odd length, so the one-at-a-time tail runs too.
            let len = pts.len() - 3;
            let mut out = vec![0xFFu8; len];
            usable_flags(&PointTests { flags: &fl, position: &pos, normal: &nrm, temperature: &t, uv_score: &sc }, glance, &mut out);
            for k in 0..len {
                let want = usable_point(fl[k], pos[k], nrm[k], t[k], sc[k], glance);
                assert_eq!(out[k], want, "point {k} {:?} at limits ({t_deg}, {u_deg})", pts[k]);
            }
        }
    }

    #[test]
    fn glancing_and_non_finite_observations_are_dropped() {
        let all = flags::VALID_DEPTH | flags::SEEN_THERMAL | flags::SEEN_UV | flags::HOT | flags::UV_HIGHLIGHT | flags::HAS_NORMAL;
        let glance = Glance::new(70.0, 80.0);
        let p = [0.0, 0.0, 2.0];
        // Facing the camera: everything counts.
        assert_eq!(usable_point(all, p, [0.0, 0.0, -1.0], 300.0, 0.5, glance), all);
        // 75 degrees off the ray: past the thermal limit (70), within the UV one (80).
        let (s, c) = 75f32.to_radians().sin_cos();
        assert_eq!(usable_point(all, p, [s, 0.0, -c], 300.0, 0.5, glance), all & !(flags::SEEN_THERMAL | flags::HOT));
        // 85 degrees: past both.
        let (s, c) = 85f32.to_radians().sin_cos();
        assert_eq!(usable_point(all, p, [s, 0.0, -c], 300.0, 0.5, glance), flags::VALID_DEPTH | flags::HAS_NORMAL);
        // No usable normal: never glancing, but the normal does not count.
        assert_eq!(usable_point(all, p, [f32::NAN, 0.0, -1.0], 300.0, 0.5, glance), all & !flags::HAS_NORMAL);
        assert_eq!(usable_point(all & !flags::HAS_NORMAL, p, [s, 0.0, -c], 300.0, 0.5, glance), all & !flags::HAS_NORMAL);
        // Non-finite temperature or score: that observation does not count.
        assert_eq!(usable_point(all, p, [0.0, 0.0, -1.0], f32::INFINITY, f32::NAN, glance), flags::VALID_DEPTH | flags::HAS_NORMAL);
    }
}

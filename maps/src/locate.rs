//! The first pass of binning a chunk: where each point goes and what of it counts. For every
//! point, its voxel (grid coordinates in the world frame), its offset inside it, and its
//! usable flags: the point's flags with the observations that do not count cleared (its normal
//! unless finite; its thermal and UV observations unless their value is finite and the RGB
//! camera's ray meets the surface within the map's incidence limits). Four points at a time
//! (SSE2 on x86-64), with the one-point version as the reference, the tail and the other
//! architectures' path; the two agree bit for bit (tested below).

use registration::flags;

use crate::fastmath::{floor4, floor4_exact, floor_i32};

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

/// Marks a point that is not integrated (no depth, too far, or outside the grid's range).
pub(crate) const NO_VOXEL: [i32; 4] = [i32::MIN; 4];

/// Grid coordinates must stay below this magnitude (voxel units) for the i32 block keys.
const LIMIT: f32 = (1u32 << 28) as f32;

/// What locating a point needs of the frame's pose.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grid {
    /// The columns of world_from_rgb's rotation divided by the voxel size, then its
    /// translation divided by the voxel size, as 4-lane vectors (last lane 0): RGB-frame
    /// metres to world voxel units.
    pub cols: [[f32; 4]; 4],
    /// Points farther than this (RGB-frame z, metres) are skipped.
    pub max_depth: f32,
}

impl Grid {
    /// Voxel-grid coordinates of an RGB-frame point (any point; lane 3 is 0), lane by lane so
    /// it compiles to a few SIMD multiply-adds.
    #[inline(always)]
    fn grid4(&self, p: [f32; 3]) -> [f32; 4] {
        let c = &self.cols;
        let mut g = [0f32; 4];
        for l in 0..4 {
            g[l] = c[0][l] * p[0] + c[1][l] * p[1] + c[2][l] * p[2] + c[3][l];
        }
        g
    }
}

/// The cloud fields of one chunk that locating reads (all the same length).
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

/// Where the first pass writes, one entry per point (all the same length).
pub(crate) struct Located<'a> {
    /// The point's voxel (lane 3 is 0), or [`NO_VOXEL`] when it is not integrated.
    pub vox: &'a mut [[i32; 4]],
    /// Its offset from the voxel's minimum corner, voxel units (lane 3 is 0; unspecified for
    /// a point that is not integrated).
    pub frac: &'a mut [[f32; 4]],
    /// Its usable flags.
    pub usable: &'a mut [u8],
}

/// Locates every point of `f` (as many as `out`'s fields and `f`'s hold): its voxel and offset
/// in the grid `grid` when it has depth in (0, max_depth] and lies within the grid's range,
/// and its usable flags: its flags with HAS_NORMAL cleared unless its normal is finite,
/// SEEN_THERMAL and HOT cleared unless its temperature is finite and it was seen within the
/// thermal limit, SEEN_UV and UV_HIGHLIGHT cleared unless its UV score is finite and it was
/// seen within the UV limit (a point without a usable normal is never glancing). Returns the
/// number of points integrated.
/// `avx2`: run the AVX2 kernels (the caller has checked that the CPU has AVX2).
pub(crate) fn locate(f: &PointTests, grid: &Grid, glance: Glance, out: &mut Located, avx2: bool) -> u32 {
    let len = [
        out.vox.len(),
        out.frac.len(),
        out.usable.len(),
        f.flags.len(),
        f.position.len(),
        f.normal.len(),
        f.temperature.len(),
        f.uv_score.len(),
    ]
    .into_iter()
    .min()
    .unwrap_or(0);
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    // SAFETY: SSE2 is part of the x86-64 baseline, so every x86-64 CPU has it; `avx2` is set
    // only where `is_x86_feature_detected!("avx2")` holds.
    let (done, mut integrated) = unsafe {
        if avx2 {
            avx2::locate(f, grid, glance, out, len)
        } else {
            sse2::locate(f, grid, glance, out, len)
        }
    };
    #[cfg(not(target_arch = "x86_64"))]
    let (done, mut integrated) = {
        let _ = avx2;
        (0, 0)
    };
    for k in done..len {
        integrated += locate_point(grid, f.flags[k], f.position[k], &mut out.vox[k], &mut out.frac[k]) as u32;
        out.usable[k] = usable_point(f.flags[k], f.position[k], f.normal[k], f.temperature[k], f.uv_score[k], glance);
    }
    integrated
}

/// The voxel `v` and offset `o` of one point with flags `fl` at `p` (RGB frame); whether it is
/// integrated (`v` is [`NO_VOXEL`] otherwise, and `o` untouched).
#[inline(always)]
fn locate_point(grid: &Grid, fl: u8, p: [f32; 3], v: &mut [i32; 4], o: &mut [f32; 4]) -> bool {
    // Depth in (0, max_depth] and |g| in range, evaluated without branches (`&`, not `&&`):
    // a NaN or infinite coordinate makes g NaN or infinite, which fails the range tests.
    let g = grid.grid4(p);
    let in_depth = (fl & flags::VALID_DEPTH != 0) & (p[2] > 0.0) & (p[2] <= grid.max_depth);
    if in_depth & floor4_exact(g) {
        // The offset as g minus the floor converted back (exact: |c| < 2^21): floor4's own
        // remainders were assembled through a dozen shuffles.
        let (c, _) = floor4(g);
        *o = [g[0] - c[0] as f32, g[1] - c[1] as f32, g[2] - c[2] as f32, g[3] - c[3] as f32];
        *v = c;
        true
    } else if in_depth & (g[0].abs() < LIMIT) & (g[1].abs() < LIMIT) & (g[2].abs() < LIMIT) {
        far_voxel(g[0], g[1], g[2], v, o);
        true
    } else {
        *v = NO_VOXEL;
        false
    }
}

/// The voxel `v` of grid point (x, y, z) beyond the fast path's 2^21 voxels (each |.| below
/// [`LIMIT`]), and its offset `o` inside it. Out of line and with the point's coordinates as
/// scalars: inlined, its tail was merged with the fast path's, which then built its offset lane
/// by lane.
#[cold]
#[inline(never)]
fn far_voxel(x: f32, y: f32, z: f32, v: &mut [i32; 4], o: &mut [f32; 4]) {
    let c = [floor_i32(x), floor_i32(y), floor_i32(z), 0];
    *o = [x - c[0] as f32, y - c[1] as f32, z - c[2] as f32, 0.0];
    *v = c;
}

/// The usable flags of one point (see [`locate`]).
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

/// The four-point version, defined twice: for SSE2 (part of x86-64, so no runtime test is
/// needed) and for AVX2 (the same intrinsics, VEX-encoded: three-operand forms need fewer
/// register copies; no FMA, so every result is the same). Every lane does what
/// [`locate_point`] and [`usable_point`] do, in the same order of f32 operations.
#[cfg(target_arch = "x86_64")]
macro_rules! four_point_kernels {
    ($feature:literal) => {
        use std::arch::x86_64::*;

        use super::{flags, locate_point, Glance, Grid, Located, PointTests, NO_VOXEL};

        /// 1.5 * 2^23 and 2^21, as in [`crate::fastmath`].
        const ROUND_MAGIC: f32 = 12_582_912.0;
        /// See [`ROUND_MAGIC`].
        const FAST_LIMIT: f32 = (1u32 << 21) as f32;

        /// Four points' `[f32; 3]` as x, y and z lanes.
        #[target_feature(enable = $feature)]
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

        /// x, y, z and w lanes back to four points' 4-lane values (a 4x4 transpose), stored
        /// with one 16-byte store each: built as arrays lane by lane, the compiler assembled
        /// them through a dozen 256-bit blends and inserts.
        #[target_feature(enable = $feature)]
        #[inline]
        fn store_points<T: Copy>(x: __m128, y: __m128, z: __m128, w: __m128, out: &mut [[T; 4]; 4]) {
            const { assert!(std::mem::size_of::<T>() == 4) };
            let t0 = _mm_unpacklo_ps(x, y); // x0 y0 x1 y1
            let t1 = _mm_unpacklo_ps(z, w); // z0 w0 z1 w1
            let t2 = _mm_unpackhi_ps(x, y); // x2 y2 x3 y3
            let t3 = _mm_unpackhi_ps(z, w); // z2 w2 z3 w3
            let rows = [_mm_movelh_ps(t0, t1), _mm_movehl_ps(t1, t0), _mm_movelh_ps(t2, t3), _mm_movehl_ps(t3, t2)];
            for (d, r) in out.iter_mut().zip(rows) {
                #[allow(unsafe_code)]
                // SAFETY: `d` is four 4-byte values (16 bytes, checked above); an unaligned
                // store writes exactly them.
                unsafe {
                    _mm_storeu_ps(d.as_mut_ptr().cast(), r)
                };
            }
        }

        /// Four f32 values as one vector.
        #[target_feature(enable = $feature)]
        #[inline]
        fn load(v: &[f32; 4]) -> __m128 {
            _mm_setr_ps(v[0], v[1], v[2], v[3])
        }

        /// |x| as lanes.
        #[target_feature(enable = $feature)]
        #[inline]
        fn abs(x: __m128) -> __m128 {
            _mm_and_ps(x, _mm_castsi128_ps(_mm_set1_epi32(0x7FFF_FFFF)))
        }

        /// Lanes where |x| < infinity (finite; false for NaN).
        #[target_feature(enable = $feature)]
        #[inline]
        fn finite(x: __m128) -> __m128 {
            _mm_cmplt_ps(abs(x), _mm_set1_ps(f32::INFINITY))
        }

        /// Lanes of `x` where `m` is set, of `y` elsewhere.
        #[target_feature(enable = $feature)]
        #[inline]
        fn select(m: __m128, x: __m128, y: __m128) -> __m128 {
            _mm_or_ps(_mm_and_ps(m, x), _mm_andnot_ps(m, y))
        }

        /// One grid axis of four points: `c[0][l] p_x + c[1][l] p_y + c[2][l] p_z + c[3][l]`,
        /// summed left to right as `Grid::grid4` does.
        #[target_feature(enable = $feature)]
        #[inline]
        fn axis(c: &[[f32; 4]; 4], l: usize, p: &[__m128; 3]) -> __m128 {
            let k = |i: usize| _mm_set1_ps(c[i][l]);
            _mm_add_ps(_mm_add_ps(_mm_add_ps(_mm_mul_ps(k(0), p[0]), _mm_mul_ps(k(1), p[1])), _mm_mul_ps(k(2), p[2])), k(3))
        }

        /// The floor of every lane (exact below 2^21, as `fastmath::floor4`) and the remainder.
        #[target_feature(enable = $feature)]
        #[inline]
        fn floor(g: __m128) -> (__m128i, __m128) {
            let magic = _mm_set1_ps(ROUND_MAGIC);
            let r = _mm_sub_ps(_mm_add_ps(g, magic), magic);
            let down = _mm_and_ps(_mm_cmpgt_ps(r, g), _mm_set1_ps(1.0));
            let fl = _mm_sub_ps(r, down);
            let i = _mm_sub_epi32(_mm_castps_si128(_mm_add_ps(fl, magic)), _mm_set1_epi32(ROUND_MAGIC.to_bits() as i32));
            (i, _mm_sub_ps(g, fl))
        }

        /// Locates the leading multiple of four points; returns how many were done and how many
        /// of those are integrated. Two loops, the voxels and then the usable flags: in one, the
        /// constants and pointers of both did not fit the 16 registers and were spilled.
        #[target_feature(enable = $feature)]
        #[inline]
        pub(super) fn locate(f: &PointTests, grid: &Grid, glance: Glance, out: &mut Located, len: usize) -> (usize, u32) {
            let integrated = voxels(&f.flags[..len], &f.position[..len], grid, &mut out.vox[..len], &mut out.frac[..len]);
            usable(f, glance, &mut out.usable[..len]);
            (len / 4 * 4, integrated)
        }

        /// The flags as four 32-bit lanes.
        #[target_feature(enable = $feature)]
        #[inline]
        fn flag_lanes(fl: &[u8; 4]) -> __m128i {
            let z = _mm_setzero_si128();
            _mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(i32::from_le_bytes(*fl)), z), z)
        }

        /// The voxels and offsets of the leading multiple of four points; returns how many of
        /// them are integrated.
        #[target_feature(enable = $feature)]
        fn voxels(flags4: &[u8], position: &[[f32; 3]], grid: &Grid, vox: &mut [[i32; 4]], frac: &mut [[f32; 4]]) -> u32 {
            let zero = _mm_setzero_ps();
            let fast_limit = _mm_set1_ps(FAST_LIMIT);
            let max_depth = _mm_set1_ps(grid.max_depth);
            let no_voxel = _mm_castsi128_ps(_mm_set1_epi32(NO_VOXEL[0]));
            let valid_depth = _mm_set1_epi32(flags::VALID_DEPTH as i32);
            // Integrated points per lane (subtracting a lane's all-ones mask adds one).
            let mut fast_count = _mm_setzero_si128();
            let mut slow_count = 0u32;
            let out = vox.as_chunks_mut::<4>().0.iter_mut().zip(frac.as_chunks_mut::<4>().0.iter_mut());
            for ((fl, p), (vox, frac)) in flags4.as_chunks::<4>().0.iter().zip(position.as_chunks::<4>().0).zip(out) {
                let fw = flag_lanes(fl);
                let pl = lanes(p);
                let pz = pl[2];
                let gx = axis(&grid.cols, 0, &pl);
                let gy = axis(&grid.cols, 1, &pl);
                let gz = axis(&grid.cols, 2, &pl);
                let has_depth = _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_and_si128(fw, valid_depth), valid_depth));
                let in_depth = _mm_and_ps(has_depth, _mm_and_ps(_mm_cmpgt_ps(pz, zero), _mm_cmple_ps(pz, max_depth)));
                let in_range = _mm_and_ps(
                    _mm_and_ps(_mm_cmplt_ps(abs(gx), fast_limit), _mm_cmplt_ps(abs(gy), fast_limit)),
                    _mm_cmplt_ps(abs(gz), fast_limit),
                );
                let fast = _mm_and_ps(in_depth, in_range);
                let (ix, ox) = floor(gx);
                let (iy, oy) = floor(gy);
                let (iz, oz) = floor(gz);
                let w = _mm_andnot_ps(fast, no_voxel);
                store_points(
                    select(fast, _mm_castsi128_ps(ix), no_voxel),
                    select(fast, _mm_castsi128_ps(iy), no_voxel),
                    select(fast, _mm_castsi128_ps(iz), no_voxel),
                    w,
                    vox,
                );
                // Lane 3 of the offset as the voxel's lane 3, which is 0 where the point is
                // integrated (unspecified otherwise, as for the one-point version).
                store_points(ox, oy, oz, w, frac);
                fast_count = _mm_sub_epi32(fast_count, _mm_castps_si128(fast));
                // Points with depth beyond the fast path's range (or NaN): one at a time.
                let slow = _mm_movemask_ps(_mm_andnot_ps(fast, in_depth));
                if slow != 0 {
                    for l in 0..4 {
                        if slow >> l & 1 != 0 {
                            slow_count += locate_point(grid, fl[l], p[l], &mut vox[l], &mut frac[l]) as u32;
                        }
                    }
                }
            }
            slow_count + horizontal_count(fast_count)
        }

        /// The usable flags of the leading multiple of four points.
        #[target_feature(enable = $feature)]
        fn usable(f: &PointTests, glance: Glance, out: &mut [u8]) {
            let len = out.len();
            let tc = _mm_set1_ps(glance.thermal_cos2);
            let uc = _mm_set1_ps(glance.uv_cos2);
            let zero = _mm_setzero_ps();
            let keep_normal = _mm_set1_epi32(flags::HAS_NORMAL as i32);
            let keep_thermal = _mm_set1_epi32((flags::SEEN_THERMAL | flags::HOT) as i32);
            let keep_uv = _mm_set1_epi32((flags::SEEN_UV | flags::UV_HIGHLIGHT) as i32);
            let keep_rest =
                _mm_set1_epi32(!(flags::HAS_NORMAL | flags::SEEN_THERMAL | flags::HOT | flags::SEEN_UV | flags::UV_HIGHLIGHT) as i32);
            let fields = f.flags[..len]
                .as_chunks::<4>()
                .0
                .iter()
                .zip(f.position[..len].as_chunks::<4>().0)
                .zip(f.normal[..len].as_chunks::<4>().0)
                .zip(f.temperature[..len].as_chunks::<4>().0)
                .zip(f.uv_score[..len].as_chunks::<4>().0);
            for (((((fl, p), n), t), sc), usable) in fields.zip(out.as_chunks_mut::<4>().0.iter_mut()) {
                let fw = flag_lanes(fl);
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
                *usable = (u32::from_le_bytes(*fl) & bytes).to_le_bytes();
            }
        }

        /// The sum of four u32 lanes.
        #[target_feature(enable = $feature)]
        #[inline]
        fn horizontal_count(c: __m128i) -> u32 {
            let s = _mm_add_epi32(c, _mm_shuffle_epi32::<0b01_00_11_10>(c));
            let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b10_11_00_01>(s));
            _mm_cvtsi128_si32(s) as u32
        }
    };
}

/// [`four_point_kernels`] for SSE2.
#[cfg(target_arch = "x86_64")]
mod sse2 {
    four_point_kernels!("sse2");
}

/// [`four_point_kernels`] for AVX2.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    four_point_kernels!("avx2");
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chunk's fields.
    #[derive(Default)]
    struct Points {
        flags: Vec<u8>,
        position: Vec<[f32; 3]>,
        normal: Vec<[f32; 3]>,
        temperature: Vec<f32>,
        uv_score: Vec<f32>,
    }

    /// Points covering every flag combination, finite and non-finite values, depths on both
    /// sides of the limit, grid coordinates beyond the fast path's range and beyond the grid's,
    /// and incidences on both sides of the limits.
    fn points() -> Points {
        let specials = [0.0f32, -0.0, 1.0, -0.5, 0.3, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3.0e38, 1e-40, 2.5e4, -3.0e6];
        let mut z = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            z
        };
        let pick = |bits: u64| -> f32 {
            if bits.is_multiple_of(8) {
                specials[(bits / 8 % specials.len() as u64) as usize]
            } else {
                (bits % 20_001) as f32 / 10_000.0 - 1.0
            }
        };
        let mut pts = Points::default();
        for k in 0..20_000u32 {
            let r = next();
            // VALID_DEPTH most of the time, so most points reach the incidence tests.
            pts.flags.push((r & 0x3F) as u8 | ((r >> 8 & 1 != 0) as u8 * flags::VALID_DEPTH));
            let r2 = next();
            let p = [pick(r2 & 0xFFFF), pick(r2 >> 16 & 0xFFFF), 0.2 + pick(r2 >> 32 & 0xFFFF) * 3.0];
            pts.position.push(p);
            let r3 = next();
            // Mostly unit normals at every angle to the ray, some special.
            let a = (k as f32) * 0.001;
            let n =
                if r3 % 16 == 0 { [pick(r3 >> 8), pick(r3 >> 24), pick(r3 >> 40)] } else { [a.sin() * 0.6, -a.cos() * 0.8, a.cos() * 0.6] };
            pts.normal.push(n);
            let r4 = next();
            pts.temperature.push(pick(r4 & 0xFFFF) * 300.0);
            pts.uv_score.push(pick(r4 >> 16));
        }
        pts
    }

    /// A pose's grid: a rotation about an oblique axis, a translation, at `voxel` metres.
    fn grid(voxel: f32, max_depth: f32) -> Grid {
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(nalgebra::Vector3::new(0.3f32, -1.0, 0.5)), 0.7);
        // Smaller translations at the tiny voxels, so that some points stay inside the grid.
        let t = [0.31f32, -1.7, 2.2].map(|c| c * (voxel / 0.01).min(1.0));
        let mut cols = [[0.0; 4]; 4];
        for c in 0..3 {
            for l in 0..3 {
                cols[c][l] = r[(l, c)] / voxel;
            }
        }
        cols[3] = [t[0] / voxel, t[1] / voxel, t[2] / voxel, 0.0];
        Grid { cols, max_depth }
    }

    #[test]
    fn four_at_a_time_agrees_with_one_at_a_time() {
        let pts = points();
        // An odd length, so the one-at-a-time tail runs too.
        let len = pts.flags.len() - 3;
        let f = PointTests {
            flags: &pts.flags,
            position: &pts.position,
            normal: &pts.normal,
            temperature: &pts.temperature,
            uv_score: &pts.uv_score,
        };
        // Both kernels where the CPU has AVX2, SSE2 alone elsewhere.
        #[cfg(target_arch = "x86_64")]
        let kernels = if std::arch::is_x86_feature_detected!("avx2") { vec![false, true] } else { vec![false] };
        #[cfg(not(target_arch = "x86_64"))]
        let kernels = vec![false];
        // At 1e-6 m voxels a coordinate of a few metres is beyond the fast path's 2^21 voxels;
        // at 2e-9 m many are beyond the grid's 2^28.
        for (avx2, (voxel, (t_deg, u_deg))) in kernels
            .iter()
            .flat_map(|&a| [(0.01, (70.0, 90.0)), (0.005, (45.0, 80.0)), (1e-6, (90.0, 10.0)), (2e-9, (0.0, 0.0))].map(|c| (a, c)))
        {
            let (grid, glance) = (grid(voxel, 3.5), Glance::new(t_deg, u_deg));
            let mut vox = vec![[7; 4]; len];
            let mut frac = vec![[7.0; 4]; len];
            let mut usable = vec![0xFF; len];
            let n = locate(&f, &grid, glance, &mut Located { vox: &mut vox, frac: &mut frac, usable: &mut usable }, avx2);
            let (mut want_n, mut far) = (0, 0);
            for k in 0..len {
                let (mut v, mut o) = ([0; 4], [0.0; 4]);
                let integrated = locate_point(&grid, pts.flags[k], pts.position[k], &mut v, &mut o);
                want_n += integrated as u32;
                far += (integrated && !floor4_exact(grid.grid4(pts.position[k]))) as u32;
                let at = format!("point {k} (flags {:#x}, at {:?}) at {voxel} m, avx2 {avx2}", pts.flags[k], pts.position[k]);
                assert_eq!(vox[k], v, "{at}");
                if integrated {
                    assert_eq!(frac[k].map(f32::to_bits), o.map(f32::to_bits), "{at}");
                }
                let u = usable_point(pts.flags[k], pts.position[k], pts.normal[k], pts.temperature[k], pts.uv_score[k], glance);
                assert_eq!(usable[k], u, "{at}, normal {:?}, limits ({t_deg}, {u_deg})", pts.normal[k]);
            }
            assert_eq!(n, want_n, "integrated at {voxel} m");
            // Every kind of point is in the sample.
            assert!(want_n > 100 && (want_n as usize) < len - 100, "{want_n} of {len} integrated at {voxel} m");
            assert!(voxel > 1e-5 || far > 100, "{far} points beyond the fast path at {voxel} m");
        }
    }

    #[test]
    fn points_fall_in_the_voxel_below_them() {
        let grid =
            Grid { cols: [[10.0, 0.0, 0.0, 0.0], [0.0, 10.0, 0.0, 0.0], [0.0, 0.0, 10.0, 0.0], [0.5, 0.0, -20.0, 0.0]], max_depth: 3.0 };
        let f = flags::VALID_DEPTH;
        let (mut v, mut o) = ([0; 4], [0.0; 4]);
        assert!(locate_point(&grid, f, [0.125, -0.05, 2.5], &mut v, &mut o));
        assert_eq!(v, [1, -1, 5, 0]);
        assert!((o[0] - 0.75).abs() < 1e-5 && (o[1] - 0.5).abs() < 1e-5 && o[2].abs() < 1e-5 && o[3] == 0.0, "{o:?}");
        // Too far, behind the camera, without depth, NaN: not integrated.
        for (fl, p) in [(f, [0.0, 0.0, 3.5]), (f, [0.0, 0.0, -1.0]), (0, [0.0, 0.0, 1.0]), (f, [f32::NAN, 0.0, 1.0])] {
            assert!(!locate_point(&grid, fl, p, &mut v, &mut o), "{fl} {p:?}");
            assert_eq!(v, NO_VOXEL);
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

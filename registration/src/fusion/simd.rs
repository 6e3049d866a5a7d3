//! Runtime dispatch of the fuser's row kernels to AVX2.
//!
//! The workspace builds for baseline x86-64 (SSE2, 4 f32 lanes). Where the CPU has AVX2 and FMA
//! (Intel from Haswell, AMD from Excavator; a CPU without FMA takes the baseline path), [`run`]
//! executes a kernel inside a `#[target_feature(enable = "avx2,fma")]` function, so that the
//! compiler vectorises the kernel's loops over 8 lanes. Rust never contracts `a * b + c`: a
//! fused multiply-add is used only where the code asks for one (`f32::mul_add`,
//! `_mm256_fmadd_ps`: the projection of eqs. 2-3 and the depth along the target camera's axis),
//! and rounds once in both paths (the x86 baseline calls libm's `fmaf`: exact, but pass A there
//! is about 3.5x slower; aarch64 has the instruction); every other f32 operation (add, mul,
//! div, sqrt, compare, min) rounds the same in SSE2 and AVX2, so both paths give the same
//! results bit for bit (asserted by `registration/tests/fusion_simd.rs`).
//!
//! [`Simd::detect`] picks AVX2 (with FMA) when the CPU has it, unless the environment variable
//! `SPECTRAMAP_SIMD=baseline` forces the baseline path (for comparisons; any other value, or
//! none, means "the best available"). `Fuser::set_simd` overrides the choice per fuser.

/// The instruction set the row kernels run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simd {
    /// The build's target (baseline x86-64: SSE2), on every CPU.
    Baseline,
    /// AVX2 and FMA (8 f32 lanes), used only where the CPU has both (otherwise as `Baseline`).
    Avx2,
}

impl Simd {
    /// The best instruction set of this CPU, or `Baseline` when `SPECTRAMAP_SIMD=baseline`.
    pub fn detect() -> Simd {
        if std::env::var("SPECTRAMAP_SIMD").is_ok_and(|v| v.eq_ignore_ascii_case("baseline")) {
            return Simd::Baseline;
        }
        if avx2_available() {
            Simd::Avx2
        } else {
            Simd::Baseline
        }
    }

    /// The instruction set the kernels actually run on when `self` is asked for (`Baseline`
    /// where the CPU lacks AVX2 or FMA).
    pub fn effective(self) -> Simd {
        match self {
            Simd::Avx2 if avx2_available() => Simd::Avx2,
            _ => Simd::Baseline,
        }
    }
}

/// Whether this CPU has AVX2 and FMA (cached by the standard library after the first call).
#[inline]
fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether a kernel asked to run on `simd` may run its AVX2 version on this CPU.
#[inline(always)]
fn use_avx2(simd: Simd) -> bool {
    simd == Simd::Avx2 && avx2_available()
}

/// Defines `$name(simd, args..)`, which runs the `#[inline(always)]` kernel `$kernel(args..)`
/// inlined into a `#[target_feature(enable = "avx2,fma")]` function where [`use_avx2`] allows it,
/// and as built otherwise. (A kernel passed as a closure to one generic AVX2 function would
/// not do: the optimiser may leave a large closure out of line, compiled without AVX2.)
macro_rules! dispatch {
    ($(#[$doc:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $kernel:path;) => {
        $(#[$doc])*
        #[inline]
        pub(super) fn $name(simd: Simd, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $kernel($($arg),*)
                }
                if use_avx2(simd) {
                    #[allow(unsafe_code)]
                    // SAFETY: `avx2` requires only that the CPU supports AVX2 and FMA, which `use_avx2`
                    // has just confirmed with `is_x86_feature_detected!`.
                    let r = unsafe { avx2($($arg),*) };
                    return r;
                }
            }
            $kernel($($arg),*)
        }
    };
}

/// Pass A over a few RGB rows: [`super::fuser::pass_a_band`], under AVX2 with its floors by
/// `roundps` (the baseline has no SSE4.1: the float adder's floors there).
#[inline]
pub(super) fn pass_a_band(simd: Simd, band: super::fuser::PassABand<'_>) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn avx2(band: super::fuser::PassABand<'_>) {
            super::fuser::pass_a_band::<true>(band)
        }
        if use_avx2(simd) {
            #[allow(unsafe_code)]
            // SAFETY: `avx2` requires only that the CPU supports AVX2 and FMA, which `use_avx2` has
            // just confirmed with `is_x86_feature_detected!`.
            unsafe {
                avx2(band)
            };
            return;
        }
    }
    super::fuser::pass_a_band::<false>(band)
}

dispatch! {
    /// Pass B over a few RGB rows: [`super::fuser::pass_b_rows`].
    fn pass_b_rows(job: super::fuser::PassBRows<'_>) -> super::fuser::Counts = super::fuser::pass_b_rows;
}

dispatch! {
    /// Pass B's branch-free phase on one block of thermal samples: [`super::fuser::texel_block`].
    fn texel_block(
        planes: &[[f32; super::fuser::SAMPLE_BLOCK]; ROW_LANES],
        in_view: &[bool; super::fuser::SAMPLE_BLOCK],
        q: (&[f32], &[f32], &[f32]),
        value: &mut [f32],
        fl: &mut [u8],
        step: super::fuser::SampleStep,
    ) -> super::fuser::RowSamples = super::fuser::texel_block;
}

dispatch! {
    /// Pass B's branch-free phase on one block of UV samples: [`super::fuser::pair_block`].
    fn pair_block(
        planes: (&[[f32; super::fuser::SAMPLE_BLOCK]; ROW_LANES], &[f32; super::fuser::SAMPLE_BLOCK]),
        in_view: &[bool; super::fuser::SAMPLE_BLOCK],
        q: (&[f32], &[f32], &[f32]),
        value: &mut [f32],
        score: &mut [f32],
        fl: &mut [u8],
        step: super::fuser::SampleStep,
    ) -> super::fuser::RowSamples = super::fuser::pair_block;
}

dispatch! {
    /// One row of thermal texels with far depths: [`super::texels::texel_row`].
    fn texel_row_far(row: &mut [super::texels::Texel], depths: (&[f32], &[f32]), image: (&[f32], &[f32])) = super::texels::texel_row::<true>;
}

dispatch! {
    /// One row of thermal texels without far depths: [`super::texels::texel_row`].
    fn texel_row_near(row: &mut [super::texels::Texel], depths: (&[f32], &[f32]), image: (&[f32], &[f32])) = super::texels::texel_row::<false>;
}

dispatch! {
    /// Whether every value is finite: [`super::uv_preprocess::all_finite`].
    fn all_finite(x: &[f32]) -> bool = super::uv_preprocess::all_finite;
}

dispatch! {
    /// Horizontal box sums of UV rows: [`super::uv_preprocess::box_rows`].
    fn box_rows(src: &[f32], dst: &mut [f32], size: (usize, usize), all_finite: bool) = super::uv_preprocess::box_rows;
}

dispatch! {
    /// Vertical box sums of UV rows: [`super::uv_preprocess::box_columns`].
    fn box_columns(hsum: &[f32], box_n: &[f32], rows: (usize, usize, usize), r: usize, out: &mut [f32]) = super::uv_preprocess::box_columns;
}

dispatch! {
    /// Column accumulators of one UV block row: [`super::uv_preprocess::column_sums`].
    fn column_sums(block_rows: &[f32], size: (usize, bool), columns: &mut [f32]) = super::uv_preprocess::column_sums;
}

dispatch! {
    /// Sharpened, normalised UV score rows: [`super::uv_preprocess::score_rows`].
    fn score_rows(job: super::uv_preprocess::ScoreRows<'_>, out: &mut [f32], row_grid: &mut [f32]) = super::uv_preprocess::score_rows;
}

dispatch! {
    /// Footprint minimum of z-buffer rows: [`super::visibility::min_quads`].
    fn min_quads(depths: &[f32], at: (usize, usize, usize), out: &mut [f32]) = super::visibility::min_quads;
}

dispatch! {
    /// Footprint minimum of the rows of two z-buffer bands: [`super::visibility::min_quads2`].
    fn min_quads2(bands: (&[f32], &[f32]), at: (usize, usize, usize), out: &mut [f32]) = super::visibility::min_quads2;
}

dispatch! {
    /// Horizontal farthest-depth filter: [`super::visibility::max_rows`].
    fn max_rows(depths: &[f32], width: usize, window: (usize, usize), out: &mut [f32]) = super::visibility::max_rows;
}

dispatch! {
    /// Vertical farthest-depth filter: [`super::visibility::max_columns`].
    fn max_columns(rows: &[f32], at: (usize, usize), window: (usize, usize), out: &mut [f32]) = super::visibility::max_columns;
}

/// One RGB row's sub-pixel positions in a target camera as pass A stored them (u, NaN where not
/// valid, and v) and that camera's (width, width - 1, height - 1) as f32
/// (`TargetCamera::footprint_constants`), from which the sample kernels decode the footprints.
pub(super) type Positions<'a> = ((&'a [f32], &'a [f32]), (f32, f32, f32));

/// [`Positions`]' camera constants in registers: decodes 8 positions into footprint codes and
/// weights a, b bit for bit as `TargetCamera::footprint_row` (its floors by `roundps`, its
/// tests and index arithmetic in its order).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct FootprintCoefficients {
    wf: std::arch::x86_64::__m256,
    umax: std::arch::x86_64::__m256,
    vmax: std::arch::x86_64::__m256,
}

#[cfg(target_arch = "x86_64")]
impl FootprintCoefficients {
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn new((wf, umax, vmax): (f32, f32, f32)) -> Self {
        use std::arch::x86_64::*;
        FootprintCoefficients { wf: _mm256_set1_ps(wf), umax: _mm256_set1_ps(umax), vmax: _mm256_set1_ps(vmax) }
    }

    /// The codes (NOT_IN_VIEW where not sampleable) and weights of 8 positions, 8 values each.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn of(&self, u: &[f32; 8], v: &[f32; 8]) -> (std::arch::x86_64::__m256i, std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
        self.with_corner(u, v).0
    }

    /// [`Self::of`] and the footprints' top-left pixel columns and rows (`u0`, `v0`: whole
    /// numbers where the code is not NOT_IN_VIEW).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    #[allow(clippy::type_complexity)]
    fn with_corner(
        &self,
        u: &[f32; 8],
        v: &[f32; 8],
    ) -> (
        (std::arch::x86_64::__m256i, std::arch::x86_64::__m256, std::arch::x86_64::__m256),
        (std::arch::x86_64::__m256, std::arch::x86_64::__m256),
    ) {
        use std::arch::x86_64::*;
        #[allow(unsafe_code)]
        // SAFETY: each array holds exactly the 8 f32 its load reads.
        let (u, v) = unsafe { (_mm256_loadu_ps(u.as_ptr()), _mm256_loadu_ps(v.as_ptr())) };
        let zero = _mm256_setzero_ps();
        // Ordered compares: NaN fails each, as the scalar `>=` and `<=`.
        let inside = _mm256_and_ps(
            _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(u, zero), _mm256_cmp_ps::<_CMP_GE_OQ>(v, zero)),
            _mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(u, self.umax), _mm256_cmp_ps::<_CMP_LE_OQ>(v, self.vmax)),
        );
        // `floor_rounded`: floor, then + 0.0.
        let (u0, v0) = (_mm256_add_ps(_mm256_floor_ps(u), zero), _mm256_add_ps(_mm256_floor_ps(v), zero));
        let idx = _mm256_add_ps(_mm256_mul_ps(v0, self.wf), _mm256_add_ps(v0, u0));
        // `small_to_u32`: the bits of idx + 2^23 minus those of 2^23.
        let magic = 8_388_608.0f32;
        let bits =
            _mm256_sub_epi32(_mm256_castps_si256(_mm256_add_ps(idx, _mm256_set1_ps(magic))), _mm256_set1_epi32(magic.to_bits() as i32));
        let not_in_view = _mm256_castsi256_ps(_mm256_set1_epi32(super::align::NOT_IN_VIEW as i32));
        let code = _mm256_castps_si256(_mm256_blendv_ps(not_in_view, _mm256_castsi256_ps(bits), inside));
        ((code, _mm256_sub_ps(u, u0), _mm256_sub_ps(v, v0)), (u0, v0))
    }
}

/// Eq. 1 for the first multiple of 8 pixels of one RGB row under AVX2 (where [`use_avx2`]
/// allows it): bit for bit [`super::fuser::unproject_pixels`] on them (the depth used, the points
/// stored by one 3-way interleave of 9 shuffles, [`interleave3`], and the flags from the lane mask
/// table); returns how many pixels it did (0 on the baseline), the caller does the rest.
#[inline]
pub(super) fn unproject_row(
    simd: Simd,
    depth: &[f32],
    rays: (&[f32], &[f32]),
    bounds: (f32, f32),
    out: (&mut [f32], &mut [[f32; 3]], &mut [u8]),
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `unproject_row_avx` requires only that the CPU supports AVX2 and FMA (which
        // `use_avx2` has just confirmed with `is_x86_feature_detected!`).
        return unsafe { unproject_row_avx(depth, rays, bounds, out) };
    }
    0
}

/// [`unproject_row`] under AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn unproject_row_avx(
    depth: &[f32],
    (ray_x, ray_y): (&[f32], &[f32]),
    (lo, hi): (f32, f32),
    (depth_m, position, fl): (&mut [f32], &mut [[f32; 3]], &mut [u8]),
) -> usize {
    use std::arch::x86_64::*;
    let n = depth.len().min(ray_x.len()).min(ray_y.len()).min(depth_m.len()).min(position.len()).min(fl.len());
    let m = 8 * (n / 8);
    let (lo, hi, nan) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi), _mm256_set1_ps(f32::NAN));
    let groups = depth[..m].chunks_exact(8).zip(ray_x[..m].chunks_exact(8).zip(ray_y[..m].chunks_exact(8)));
    let outs = depth_m[..m].chunks_exact_mut(8).zip(position[..m].chunks_exact_mut(8).zip(fl[..m].chunks_exact_mut(8)));
    for ((z, (x, y)), (zo, (p, f))) in groups.zip(outs) {
        let Ok(p) = <&mut [[f32; 3]; 8]>::try_from(p) else { continue };
        #[allow(unsafe_code)]
        // SAFETY: every chunk holds exactly 8 values (`chunks_exact(8)`): 8 f32 for each load and
        // the depth store.
        let (z, ok, px, py) = unsafe {
            let z = _mm256_loadu_ps(z.as_ptr());
            let ok = _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(z, lo), _mm256_cmp_ps::<_CMP_LE_OQ>(z, hi));
            let (px, py) = (_mm256_mul_ps(_mm256_loadu_ps(x.as_ptr()), z), _mm256_mul_ps(_mm256_loadu_ps(y.as_ptr()), z));
            let z = _mm256_blendv_ps(nan, z, ok);
            _mm256_storeu_ps(zo.as_mut_ptr(), z);
            (z, ok, px, py)
        };
        interleave3([_mm256_blendv_ps(nan, px, ok), _mm256_blendv_ps(nan, py, ok), z], p);
        // Byte k of LANE_BYTES[mask] is 0 or 1: times the flag, without carries.
        let valid = LANE_BYTES[_mm256_movemask_ps(ok) as usize & 0xff] * crate::cloud::flags::VALID_DEPTH as u64;
        f.copy_from_slice(&valid.to_le_bytes());
    }
    m
}

/// The rows of the normals' three planes (depth, ray x/z, ray y/z) around an image row, each
/// `[up, centre, down]` from column 0, and the pixel step of the differences.
pub(super) type NormalRows<'a, 'b> = (&'b [[&'a [f32]; 3]; 3], usize);

/// The branch-free pass of the normals over one block under AVX2 (where [`use_avx2`] allows it,
/// for steps 1 to 3): bit for bit [`super::normals::interior_normals`] on the first multiple of 8
/// pixels of `block` (interior pixel k at column `start + k + step`; the same operations in the
/// same order, `-1 / len` as the negated `1 / len`, which rounds the same); returns how many
/// pixels it did (0 otherwise).
#[inline]
pub(super) fn normals_block(
    simd: Simd,
    (rows, step): NormalRows<'_, '_>,
    start: usize,
    max_jump_rel: f32,
    block: &mut [[f32; 3]],
    block_flags: &mut [u8],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `normals_block_avx` requires only that the CPU supports AVX2 and FMA (which
        // `use_avx2` has just confirmed with `is_x86_feature_detected!`).
        return unsafe {
            match step {
                1 => normals_block_avx::<1>(rows, start, max_jump_rel, (block, block_flags)),
                2 => normals_block_avx::<2>(rows, start, max_jump_rel, (block, block_flags)),
                3 => normals_block_avx::<3>(rows, start, max_jump_rel, (block, block_flags)),
                _ => 0,
            }
        };
    }
    0
}

/// [`normals_block`] under AVX2 for the step `S` (a constant, so that the neighbours are fixed
/// offsets from 9 row pointers).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn normals_block_avx<const S: usize>(
    rows: &[[&[f32]; 3]; 3],
    start: usize,
    max_jump_rel: f32,
    (block, block_flags): (&mut [[f32; 3]], &mut [u8]),
) -> usize {
    use std::arch::x86_64::*;
    let m = 8 * (block.len().min(block_flags.len()) / 8);
    // Every row must hold the columns start .. start + m + 2S that the loads read.
    let end = start + m + 2 * S;
    let [[zu, zc, zd], [xu, xc, xd], [yu, yc, yd]] = *rows;
    if zu.len() < end || zc.len() < end || zd.len() < end || xu.len() < end || xc.len() < end {
        return 0;
    }
    if xd.len() < end || yu.len() < end || yc.len() < end || yd.len() < end {
        return 0;
    }
    let (jump_rel, nan, zero) = (_mm256_set1_ps(max_jump_rel), _mm256_set1_ps(f32::NAN), _mm256_setzero_ps());
    let (abs_mask, sign, one) = (_mm256_set1_ps(f32::from_bits(0x7fff_ffff)), _mm256_set1_ps(-0.0), _mm256_set1_ps(1.0));
    // No closures below: a closure does not inherit `target_feature`, and its intrinsics would be
    // calls.
    for (g, (nrm, fl)) in block[..m].chunks_exact_mut(8).zip(block_flags[..m].chunks_exact_mut(8)).enumerate() {
        let Ok(nrm) = <&mut [[f32; 3]; 8]>::try_from(nrm) else { continue };
        let Ok(fl) = <&mut [u8; 8]>::try_from(fl) else { continue };
        let at = start + 8 * g;
        macro_rules! load {
            ($p:expr, $off:expr) => {{
                #[allow(unsafe_code)]
                // SAFETY: at + $off + 8 <= start + m + 2S <= the row's length (checked above).
                let v = unsafe { _mm256_loadu_ps($p.as_ptr().add(at + $off)) };
                v
            }};
        }
        // [x * z, y * z, z] of the pixel at a row and column offset.
        macro_rules! point {
            ($x:expr, $y:expr, $z:expr, $off:expr) => {{
                let z = load!($z, $off);
                [_mm256_mul_ps(load!($x, $off), z), _mm256_mul_ps(load!($y, $off), z), z]
            }};
        }
        let p = point!(xc, yc, zc, S);
        let zp = p[2];
        let (left, right, up, down) = (point!(xc, yc, zc, 0), point!(xc, yc, zc, 2 * S), point!(xu, yu, zu, S), point!(xd, yd, zd, S));
        let max_jump = _mm256_mul_ps(jump_rel, zp);
        macro_rules! on {
            ($q:expr) => {
                _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_and_ps(_mm256_sub_ps($q[2], zp), abs_mask), max_jump)
            };
        }
        let (on_r, on_l, on_d, on_u) = (on!(right), on!(left), on!(down), on!(up));
        let all = _mm256_and_ps(_mm256_and_ps(_mm256_and_ps(on_r, on_l), on_d), on_u);
        // A neighbour off the pixel's surface (across a depth edge, or without depth) is
        // replaced by the pixel itself: `normal_at`'s one-sided difference; no normal where both
        // neighbours along a direction are off. Most groups have all four neighbours on.
        let (ok, [right, left, down, up]) = if _mm256_movemask_ps(all) == 0xff {
            (all, [right, left, down, up])
        } else {
            let ok = _mm256_and_ps(_mm256_or_ps(on_r, on_l), _mm256_or_ps(on_d, on_u));
            macro_rules! or_p {
                ($q:expr, $on:expr) => {
                    [_mm256_blendv_ps(p[0], $q[0], $on), _mm256_blendv_ps(p[1], $q[1], $on), _mm256_blendv_ps(p[2], $q[2], $on)]
                };
            }
            (ok, [or_p!(right, on_r), or_p!(left, on_l), or_p!(down, on_d), or_p!(up, on_u)])
        };
        let dx = [_mm256_sub_ps(right[0], left[0]), _mm256_sub_ps(right[1], left[1]), _mm256_sub_ps(right[2], left[2])];
        let dy = [_mm256_sub_ps(down[0], up[0]), _mm256_sub_ps(down[1], up[1]), _mm256_sub_ps(down[2], up[2])];
        macro_rules! cross {
            ($a:expr, $b:expr) => {
                _mm256_sub_ps(_mm256_mul_ps(dx[$a], dy[$b]), _mm256_mul_ps(dx[$b], dy[$a]))
            };
        }
        let nv = [cross!(1, 2), cross!(2, 0), cross!(0, 1)];
        let sq = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(nv[0], nv[0]), _mm256_mul_ps(nv[1], nv[1])), _mm256_mul_ps(nv[2], nv[2]));
        let len = _mm256_sqrt_ps(sq);
        let dot = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(nv[0], p[0]), _mm256_mul_ps(nv[1], p[1])), _mm256_mul_ps(nv[2], p[2]));
        let inv = _mm256_div_ps(one, len);
        let s = _mm256_blendv_ps(inv, _mm256_xor_ps(inv, sign), _mm256_cmp_ps::<_CMP_GT_OQ>(dot, zero));
        let valid = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_GT_OQ>(len, zero));
        let out = [
            _mm256_blendv_ps(nan, _mm256_mul_ps(nv[0], s), valid),
            _mm256_blendv_ps(nan, _mm256_mul_ps(nv[1], s), valid),
            _mm256_blendv_ps(nan, _mm256_mul_ps(nv[2], s), valid),
        ];
        interleave3(out, nrm);
        let missing = _mm256_cmp_ps::<_CMP_UNORD_Q>(out[0], out[0]);
        let has = !_mm256_movemask_ps(missing) as usize & 0xff;
        *fl = (u64::from_le_bytes(*fl) | (LANE_BYTES[has] * crate::cloud::flags::HAS_NORMAL as u64)).to_le_bytes();
    }
    m
}

/// Stores 8 points given as their x, y and z lanes into `dst` interleaved (`[x0, y0, z0], [x1,
/// ...]`) by 9 shuffles: in-lane shuffles into the six 4-value runs, then 128-bit permutes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn interleave3([x, y, z]: [std::arch::x86_64::__m256; 3], dst: &mut [[f32; 3]; 8]) {
    use std::arch::x86_64::*;
    let xy = _mm256_shuffle_ps::<0b10_00_10_00>(x, y); // x0 x2 y0 y2 | x4 x6 y4 y6
    let yz = _mm256_shuffle_ps::<0b11_01_11_01>(y, z); // y1 y3 z1 z3 | y5 y7 z5 z7
    let zx = _mm256_shuffle_ps::<0b11_01_10_00>(z, x); // z0 z2 x1 x3 | z4 z6 x5 x7
    let r03 = _mm256_shuffle_ps::<0b10_00_10_00>(xy, zx); // x0 y0 z0 x1 | x4 y4 z4 x5
    let r14 = _mm256_shuffle_ps::<0b11_01_10_00>(yz, xy); // y1 z1 x2 y2 | y5 z5 x6 y6
    let r25 = _mm256_shuffle_ps::<0b11_01_11_01>(zx, yz); // z2 x3 y3 z3 | z6 x7 y7 z7
    let dst: *mut f32 = dst.as_mut_ptr().cast();
    #[allow(unsafe_code)]
    // SAFETY: `dst` points to 8 points, 24 contiguous f32: three 8-f32 stores at 0, 8 and 16.
    unsafe {
        _mm256_storeu_ps(dst, _mm256_permute2f128_ps::<0x20>(r03, r14));
        _mm256_storeu_ps(dst.add(8), _mm256_permute2f128_ps::<0x30>(r25, r03));
        _mm256_storeu_ps(dst.add(16), _mm256_permute2f128_ps::<0x31>(r14, r25));
    }
}

/// Values per footprint of pass B's gathers ([`gather_texels`], [`gather_pairs`]).
pub(super) const ROW_LANES: usize = 8;

/// Pass B's load phase on thermal texels: per code `c = code[k]` (for `k < code.len() <= N`),
/// whether it is in view (`c < texels.len()`) and the 8 values of `texels[c]` (of the last
/// texel for a point not in view: the caller masks it) into element `k` of the 8 `planes`, so
/// that the arithmetic reads one plane per value with plain vector loads. Under AVX2 eight
/// points at a time: 8 row loads and a 24-shuffle transpose (the vectoriser's own
/// transposition of per-point rows took about three times as many). Copies only: both paths
/// give the same planes bit for bit. `texels` must not be empty (else nothing is written).
#[inline]
pub(super) fn gather_texels<const N: usize>(
    simd: Simd,
    texels: &[[f32; ROW_LANES]],
    code: &[u32],
    in_view: &mut [bool; N],
    planes: &mut [[f32; N]; ROW_LANES],
) {
    let n = code.len().min(N);
    if texels.is_empty() {
        return;
    }
    let last = texels.len() - 1;
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `gather_texels_avx` requires only that the CPU supports AVX2 and FMA (which
        // `use_avx2` has just confirmed with `is_x86_feature_detected!`).
        unsafe {
            done = gather_texels_avx(texels, &code[..n], in_view, planes)
        };
    }
    for k in done..n {
        let c = code[k] as usize;
        in_view[k] = c <= last;
        for (plane, &x) in planes.iter_mut().zip(&texels[c.min(last)]) {
            plane[k] = x;
        }
    }
}

/// The UV camera's images as pass B reads them: the footprints' nearest depths (indexed by
/// the footprint codes, rows of `width + 1`), the intensity and score images (`width` x
/// `height`, row-major) and (width, height).
pub(super) type UvImages<'a> = (&'a [f32], (&'a [f32], &'a [f32]), (usize, usize));

/// The pixel indices `[i00, i01, i10, i11]` of the footprint whose top-left pixel is (`u0`,
/// `v0`) in a `w` x `h` image, the right column and bottom row clamped to the image (as
/// [`super::align::Footprint::at`] clamps them).
#[inline(always)]
fn clamped_footprint((u0, v0): (usize, usize), (w, h): (usize, usize)) -> [usize; 4] {
    let i00 = v0 * w + u0;
    let right = usize::from(u0 + 1 < w);
    let i10 = i00 + if v0 + 1 < h { w } else { 0 };
    [i00, i00 + right, i10, i10 + right]
}

/// Pass B's load phase on the UV camera's images (the block path: the baseline, a row's tail):
/// per code `c = code[k]` (for `k < code.len() <= N`), whether it is in view
/// (`c < near_img.len()`), the footprint's nearest depth `near_img[c]` into `near[k]`, and its
/// four pixels of the intensity `d` and score `s` images as the 8 values `[d00, s00, d01, s01,
/// d10, s10, d11, s11]` into element `k` of the `planes` (those of the last code for a point not
/// in view: the caller masks them). Nothing is written if `near_img` is empty or the images
/// are smaller than their size.
#[inline]
pub(super) fn gather_pairs<const N: usize>(
    (near_img, (data, score), (w, h)): UvImages<'_>,
    code: &[u32],
    (in_view, near): (&mut [bool; N], &mut [f32; N]),
    planes: &mut [[f32; N]; ROW_LANES],
) {
    let (n, limit) = (code.len().min(N), near_img.len());
    if limit == 0 || w == 0 || h == 0 || data.len() < w * h || score.len() < w * h {
        return;
    }
    let stride = w + 1;
    for k in 0..n {
        let c = code[k] as usize;
        in_view[k] = c < limit;
        let c = c.min(limit - 1);
        near[k] = near_img[c];
        let [i00, i01, i10, i11] = clamped_footprint(((c % stride).min(w - 1), (c / stride).min(h - 1)), (w, h));
        let values = [data[i00], score[i00], data[i01], score[i01], data[i10], score[i10], data[i11], score[i11]];
        for (plane, x) in planes.iter_mut().zip(values) {
            plane[k] = x;
        }
    }
}

/// The 8x8 transpose of eight rows of 8 f32: column `j` of the result holds element `j` of
/// every row (24 shuffles).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn transpose8(r: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    let t0 = _mm256_unpacklo_ps(r[0], r[1]);
    let t1 = _mm256_unpackhi_ps(r[0], r[1]);
    let t2 = _mm256_unpacklo_ps(r[2], r[3]);
    let t3 = _mm256_unpackhi_ps(r[2], r[3]);
    let t4 = _mm256_unpacklo_ps(r[4], r[5]);
    let t5 = _mm256_unpackhi_ps(r[4], r[5]);
    let t6 = _mm256_unpacklo_ps(r[6], r[7]);
    let t7 = _mm256_unpackhi_ps(r[6], r[7]);
    let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    [
        _mm256_permute2f128_ps::<0x20>(u0, u4),
        _mm256_permute2f128_ps::<0x20>(u1, u5),
        _mm256_permute2f128_ps::<0x20>(u2, u6),
        _mm256_permute2f128_ps::<0x20>(u3, u7),
        _mm256_permute2f128_ps::<0x31>(u0, u4),
        _mm256_permute2f128_ps::<0x31>(u1, u5),
        _mm256_permute2f128_ps::<0x31>(u2, u6),
        _mm256_permute2f128_ps::<0x31>(u3, u7),
    ]
}

/// Stores the 8 columns of one group of 8 points at `first..first + 8` of the planes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn store_columns<const N: usize>(columns: [std::arch::x86_64::__m256; 8], first: usize, planes: &mut [[f32; N]; ROW_LANES]) {
    for (plane, c) in planes.iter_mut().zip(columns) {
        let dst = &mut plane[first..first + 8];
        #[allow(unsafe_code)]
        // SAFETY: `dst` holds exactly the 8 f32 the store writes.
        unsafe {
            std::arch::x86_64::_mm256_storeu_ps(dst.as_mut_ptr(), c)
        };
    }
}

/// [`gather_texels`] for the first multiple of 8 codes under AVX2; returns how many it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn gather_texels_avx<const N: usize>(
    texels: &[[f32; ROW_LANES]],
    code: &[u32],
    in_view: &mut [bool; N],
    planes: &mut [[f32; N]; ROW_LANES],
) -> usize {
    use std::arch::x86_64::*;
    let Some(last) = texels.len().checked_sub(1) else { return 0 };
    let Ok(last32) = u32::try_from(last) else { return 0 };
    // Whole groups only; chunks of 8 so that no index is checked per point.
    let m = 8 * (code.len().min(N) / 8);
    for (g, (codes, views)) in code[..m].chunks_exact(8).zip(in_view[..m].chunks_exact_mut(8)).enumerate() {
        let first = 8 * g;
        let clamped = clamp_codes(codes, last32, views);
        let mut r = [_mm256_setzero_ps(); 8];
        for (r, &c) in r.iter_mut().zip(&clamped) {
            #[allow(unsafe_code)]
            // SAFETY: c <= last = texels.len() - 1 (`clamp_codes`), and a texel holds exactly
            // the 8 f32 the load reads.
            unsafe {
                *r = _mm256_loadu_ps(texels.get_unchecked(c as usize).as_ptr())
            };
        }
        store_columns(transpose8(r), first, planes);
    }
    m
}

/// Pass B's thermal samples of one RGB row under AVX2 (where [`use_avx2`] allows it): per group
/// of 8 points the texels loaded and transposed as in [`gather_texels`], then the tests and the
/// bilinear arithmetic of [`super::fuser::texel_block`] in registers (the same operations in the
/// same order: the same values, flags and counts bit for bit), without the stack planes; returns
/// how many points it did (a multiple of 8; 0 on the baseline or without texels) and their counts.
#[inline]
pub(super) fn texel_samples(
    simd: Simd,
    texels: &[[f32; ROW_LANES]],
    q: Positions<'_>,
    depth: RowDepth<'_>,
    out: (&mut [f32], &mut [u8]),
    step: super::fuser::SampleStep,
) -> (usize, super::fuser::RowSamples) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `texel_samples_avx` requires only that the CPU supports AVX2 and FMA (which
        // `use_avx2` has just confirmed with `is_x86_feature_detected!`).
        return unsafe { texel_samples_avx(texels, q, depth, out, step) };
    }
    (0, super::fuser::RowSamples::default())
}

/// Pass A's splat of one row of points into a z-buffer `zbuf` (per point its pixel index `idx`
/// and depth `z`: the buffer keeps the smaller of its value and the depth, as
/// `*d = if z < *d { z } else { *d }`) under AVX2, where [`use_avx2`] allows it (else false:
/// nothing done). A group of 8 points on 8 consecutive pixels (as where the camera samples about
/// one pixel per RGB pixel along a row) takes one vector minimum; the others point by point.
///
/// # Safety
/// Every index of `idx[..min(idx.len(), z.len())]` must be below `zbuf.len()`.
#[inline]
#[allow(unsafe_code)]
pub(super) unsafe fn splat_row(simd: Simd, zbuf: &mut [f32], idx: &[u32], z: &[f32]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `splat_row_avx` requires that the CPU supports AVX2 and FMA (which `use_avx2` has
        // just confirmed) and this function's own contract, passed on.
        unsafe {
            splat_row_avx(zbuf, idx, z)
        };
        return true;
    }
    false
}

/// [`splat_row`] under AVX2 (the same contract).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(unsafe_code)]
unsafe fn splat_row_avx(zbuf: &mut [f32], idx: &[u32], z: &[f32]) {
    use std::arch::x86_64::*;
    let n = idx.len().min(z.len());
    let m = 8 * (n / 8);
    let len = zbuf.len();
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let one = |zbuf: &mut [f32], i: u32, z: f32| {
        #[allow(unsafe_code)]
        // SAFETY: i < zbuf.len() by the contract.
        let d = unsafe { zbuf.get_unchecked_mut(i as usize) };
        *d = if z < *d { z } else { *d };
    };
    // Groups off the consecutive pattern in a row, and groups left to do point by point before
    // the next try (a camera with several points a pixel, as the thermal one, never matches).
    let (mut misses, mut skip) = (0u32, 0u32);
    for (i8, z8) in idx[..m].chunks_exact(8).zip(z[..m].chunks_exact(8)) {
        if skip == 0 {
            #[allow(unsafe_code)]
            // SAFETY: `i8` and `z8` hold exactly the 8 values each load reads; the vector
            // minimum reads and writes zbuf[base..base + 8], base + 8 <= len checked.
            unsafe {
                let iv = _mm256_loadu_si256(i8.as_ptr().cast());
                let first = _mm256_cvtsi256_si32(iv);
                let consecutive = _mm256_cmpeq_epi32(iv, _mm256_add_epi32(_mm256_set1_epi32(first), iota));
                let base = first as u32 as usize;
                if _mm256_movemask_epi8(consecutive) == -1 && base + 8 <= len {
                    let p = zbuf.as_mut_ptr().add(base);
                    _mm256_storeu_ps(p, _mm256_min_ps(_mm256_loadu_ps(z8.as_ptr()), _mm256_loadu_ps(p)));
                    misses = 0;
                    continue;
                }
            }
            misses += 1;
            if misses == 4 {
                (misses, skip) = (0, 16);
            }
        } else {
            skip -= 1;
        }
        for (&i, &z) in i8.iter().zip(z8) {
            one(zbuf, i, z);
        }
    }
    for (&i, &z) in idx[m..n].iter().zip(&z[m..n]) {
        one(zbuf, i, z);
    }
}

/// [`texel_samples`] under AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn texel_samples_avx(
    texels: &[[f32; ROW_LANES]],
    ((qu, qv), camera): Positions<'_>,
    ((qd, qx, qy), (rot, t)): RowDepth<'_>,
    (value, fl): (&mut [f32], &mut [u8]),
    step: super::fuser::SampleStep,
) -> (usize, super::fuser::RowSamples) {
    use std::arch::x86_64::*;
    let mut counts = super::fuser::RowSamples::default();
    let Some(last) = texels.len().checked_sub(1) else { return (0, counts) };
    // Byte offsets of the texels in u32 below (32 bytes each): more than 2^27 go to the block path.
    let Ok(last32) = u32::try_from(last) else { return (0, counts) };
    if last32 >= 1 << 27 {
        return (0, counts);
    }
    let n = qu.len().min(qv.len()).min(qd.len()).min(qx.len()).min(qy.len()).min(value.len()).min(fl.len());
    let m = 8 * (n / 8);
    let (depth_of, footprint_of) = (DepthCoefficients::new(rot, t), FootprintCoefficients::new(camera));
    let super::fuser::SampleStep { tol, thr, seen_flag, high_flag, edge_test } = step;
    let (tol0, tol1, thr_v) = (_mm256_set1_ps(tol.0), _mm256_set1_ps(tol.1), _mm256_set1_ps(thr));
    let edge = _mm256_castsi256_ps(_mm256_set1_epi32(if edge_test { -1 } else { 0 }));
    let (nan, abs_mask, inf) = (_mm256_set1_ps(f32::NAN), _mm256_set1_ps(f32::from_bits(0x7fff_ffff)), _mm256_set1_ps(f32::INFINITY));
    let last_v = _mm256_set1_epi32(last32 as i32);
    let (mut n_seen, mut n_occluded, mut n_mixed, mut n_high) =
        (_mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256());
    let points = qd[..m].chunks_exact(8).zip(qx[..m].chunks_exact(8).zip(qy[..m].chunks_exact(8)));
    let groups = qu[..m].chunks_exact(8).zip(qv[..m].chunks_exact(8)).zip(points);
    for (((u, v), z), (value, fl)) in groups.zip(value[..m].chunks_exact_mut(8).zip(fl[..m].chunks_exact_mut(8))) {
        let (Ok(fl), Ok(u), Ok(v)) = (<&mut [u8; 8]>::try_from(fl), <&[f32; 8]>::try_from(u), <&[f32; 8]>::try_from(v)) else { continue };
        let (c, a, b) = footprint_of.of(u, v);
        #[allow(unsafe_code)]
        // SAFETY: every chunk holds exactly 8 values (`chunks_exact(8)`): 8 f32 for the value
        // store; each code is clamped to last = texels.len() - 1 before its
        // texel (exactly the 8 f32 the load reads) is loaded, at byte offset 32 * code (below
        // 2^32: last < 2^27, checked above).
        let (r, in_view, z) = unsafe {
            let clamped = _mm256_min_epu32(c, last_v);
            let in_view = _mm256_castsi256_ps(_mm256_cmpeq_epi32(clamped, c));
            // Byte offsets (a texel is 32 bytes): one vector shift instead of one per point.
            let mut offsets = [0u32; 8];
            _mm256_storeu_si256(offsets.as_mut_ptr().cast(), _mm256_slli_epi32::<5>(clamped));
            let base = texels.as_ptr().cast::<u8>();
            let mut r = [_mm256_setzero_ps(); 8];
            for (r, &o) in r.iter_mut().zip(&offsets) {
                *r = _mm256_loadu_ps(base.add(o as usize).cast());
            }
            (r, in_view, depth_of.of(z))
        };
        // [near, far, d00, d01, d10, d11, d01 - d00, d11 - d10], one plane per value.
        let [near, far, d00, _, d10, _, d_top, d_bottom] = transpose8(r);
        let margin = _mm256_add_ps(tol0, _mm256_mul_ps(tol1, z));
        let visible = _mm256_cmp_ps::<_CMP_LE_OQ>(z, _mm256_add_ps(near, margin));
        let mixed = _mm256_and_ps(edge, _mm256_cmp_ps::<_CMP_GT_OQ>(far, _mm256_add_ps(z, margin)));
        let top = _mm256_add_ps(d00, _mm256_mul_ps(a, d_top));
        let bottom = _mm256_add_ps(d10, _mm256_mul_ps(a, d_bottom));
        let x = _mm256_add_ps(top, _mm256_mul_ps(b, _mm256_sub_ps(bottom, top)));
        let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(x, abs_mask), inf);
        let seen = _mm256_andnot_ps(mixed, _mm256_and_ps(_mm256_and_ps(in_view, visible), finite));
        #[allow(unsafe_code)]
        // SAFETY: `value` holds exactly the 8 f32 the store writes.
        unsafe {
            _mm256_storeu_ps(value.as_mut_ptr(), _mm256_blendv_ps(nan, x, seen))
        };
        let high = _mm256_and_ps(seen, _mm256_cmp_ps::<_CMP_GT_OQ>(x, thr_v));
        let (ms, mh) = (_mm256_movemask_ps(seen) as usize & 0xff, _mm256_movemask_ps(high) as usize & 0xff);
        let bits = (LANE_BYTES[ms] * seen_flag as u64) | (LANE_BYTES[mh] * high_flag as u64);
        *fl = (u64::from_le_bytes(*fl) | bits).to_le_bytes();
        // Counted per lane: minus the all-ones masks.
        let occluded = _mm256_andnot_ps(visible, in_view);
        let mixed_seen = _mm256_and_ps(_mm256_and_ps(in_view, visible), mixed);
        n_seen = _mm256_sub_epi32(n_seen, _mm256_castps_si256(seen));
        n_occluded = _mm256_sub_epi32(n_occluded, _mm256_castps_si256(occluded));
        n_mixed = _mm256_sub_epi32(n_mixed, _mm256_castps_si256(mixed_seen));
        n_high = _mm256_sub_epi32(n_high, _mm256_castps_si256(high));
    }
    counts.seen = lane_total(n_seen);
    counts.occluded = lane_total(n_occluded);
    counts.mixed = lane_total(n_mixed);
    counts.high = lane_total(n_high);
    (m, counts)
}

/// Pass B's UV samples of one RGB row under AVX2 (where [`use_avx2`] allows it): per group of
/// 8 points the nearest depths and the footprints' pixels read from the intensity and score
/// images (where every footprint lies within 8 pixels of the first one's, as along an RGB row,
/// one load and one lane permute per plane, [`window_of`]; else per point four 64-bit loads, two
/// pixels each, where the footprint lies inside the image's last column and row, the clamped
/// indices of [`gather_pairs`] in a group with one on them, and transposed), then the tests and
/// the bilinear arithmetic of [`super::fuser::pair_block`] in registers (the same operations in
/// the same order: the same values, scores, flags and counts bit for bit); returns how many
/// points it did (a multiple of 8; 0 on the baseline, or for an image narrower or shorter than 2
/// pixels) and their counts. The images as for [`gather_pairs`].
#[inline]
pub(super) fn pair_samples(
    simd: Simd,
    images: UvImages<'_>,
    q: Positions<'_>,
    depth: RowDepth<'_>,
    out: (&mut [f32], &mut [f32], &mut [u8]),
    step: super::fuser::SampleStep,
) -> (usize, super::fuser::RowSamples) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `pair_samples_avx` requires only that the CPU supports AVX2 and FMA (which
        // `use_avx2` has just confirmed with `is_x86_feature_detected!`).
        return unsafe { pair_samples_avx(images, q, depth, out, step) };
    }
    (0, super::fuser::RowSamples::default())
}

/// Four registers holding per lane k (k < 4) and k + 4 the values `[x0, x1, x2, x3]` (lane k in
/// the low 128 bits) as the four planes x0, x1, x2, x3 of the lanes 0-7 (8 shuffles).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn quads_to_planes(r: [std::arch::x86_64::__m256; 4]) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    let (t0, t1) = (_mm256_castps_pd(_mm256_unpacklo_ps(r[0], r[1])), _mm256_castps_pd(_mm256_unpackhi_ps(r[0], r[1])));
    let (t2, t3) = (_mm256_castps_pd(_mm256_unpacklo_ps(r[2], r[3])), _mm256_castps_pd(_mm256_unpackhi_ps(r[2], r[3])));
    [
        _mm256_castpd_ps(_mm256_unpacklo_pd(t0, t2)),
        _mm256_castpd_ps(_mm256_unpackhi_pd(t0, t2)),
        _mm256_castpd_ps(_mm256_unpacklo_pd(t1, t3)),
        _mm256_castpd_ps(_mm256_unpackhi_pd(t1, t3)),
    ]
}

/// [`pair_samples_avx`]'s footprint pixels for a group with a footprint on the last column or
/// row (rare: a position exactly on it): the clamped indices of [`clamped_footprint`] from the
/// top-left pixels (`u0`, `v0`: 0 where not in view), bounds-checked.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[cold]
#[inline(never)]
#[allow(clippy::type_complexity)]
fn edge_quads(
    (data, score): (&[f32], &[f32]),
    (w, h): (usize, usize),
    (u0, v0): (std::arch::x86_64::__m256, std::arch::x86_64::__m256),
) -> ([std::arch::x86_64::__m256; 4], [std::arch::x86_64::__m256; 4]) {
    use std::arch::x86_64::*;
    let (mut cu, mut cv) = ([0.0f32; 8], [0.0f32; 8]);
    #[allow(unsafe_code)]
    // SAFETY: `cu` and `cv` hold exactly the 8 f32 each store writes.
    unsafe {
        _mm256_storeu_ps(cu.as_mut_ptr(), u0);
        _mm256_storeu_ps(cv.as_mut_ptr(), v0);
    }
    let (mut dr, mut sr) = ([_mm256_setzero_ps(); 4], [_mm256_setzero_ps(); 4]);
    let corner = |k: usize| clamped_footprint(((cu[k] as usize).min(w - 1), (cv[k] as usize).min(h - 1)), (w, h));
    for k in 0..4 {
        let ([a00, a01, a10, a11], [b00, b01, b10, b11]) = (corner(k), corner(k + 4));
        dr[k] = _mm256_setr_ps(data[a00], data[a01], data[a10], data[a11], data[b00], data[b01], data[b10], data[b11]);
        sr[k] = _mm256_setr_ps(score[a00], score[a01], score[a10], score[a11], score[b00], score[b01], score[b10], score[b11]);
    }
    (dr, sr)
}

/// [`pair_samples_avx`]'s window test of one group: where every lane is in view, none has a
/// footprint on the last column or row, and every top-left pixel index `i00` (and footprint code
/// `code`) lies 0 to 7 above the first lane's, that first index and the lanes' offsets from it
/// (the same for the codes), the reads in bounds of `width`-wide images of `pixels` values and a
/// nearest-depth image of `codes` values; None otherwise (the group gathers its pixels lane by
/// lane).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::type_complexity)]
fn window_of(
    in_view: std::arch::x86_64::__m256,
    edge: std::arch::x86_64::__m256,
    (i00, code): (std::arch::x86_64::__m256i, std::arch::x86_64::__m256i),
    (width, pixels, codes): (usize, usize, usize),
) -> Option<((usize, std::arch::x86_64::__m256i), (usize, std::arch::x86_64::__m256i))> {
    use std::arch::x86_64::*;
    if _mm256_movemask_ps(in_view) != 0xff || _mm256_movemask_ps(edge) != 0 {
        return None;
    }
    // In view: both non-negative (below 2^23).
    let (base, base_c) = (_mm256_cvtsi256_si32(i00), _mm256_cvtsi256_si32(code));
    let (off, off_c) = (_mm256_sub_epi32(i00, _mm256_set1_epi32(base)), _mm256_sub_epi32(code, _mm256_set1_epi32(base_c)));
    // Both offsets 0..=7 (as unsigned: a negative one has high bits) where their or is.
    if _mm256_testz_si256(_mm256_or_si256(off, off_c), _mm256_set1_epi32(!7)) == 0 {
        return None;
    }
    let (base, base_c) = (base as u32 as usize, base_c as u32 as usize);
    (base + width + 9 <= pixels && base_c + 8 <= codes).then_some(((base, off), (base_c, off_c)))
}

/// [`pair_samples`] under AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn pair_samples_avx(
    (near_img, (data, score_img), (w, h)): UvImages<'_>,
    ((qu, qv), camera): Positions<'_>,
    ((qd, qx, qy), (rot, t)): RowDepth<'_>,
    (value, score, fl): (&mut [f32], &mut [f32], &mut [u8]),
    step: super::fuser::SampleStep,
) -> (usize, super::fuser::RowSamples) {
    use std::arch::x86_64::*;
    let mut counts = super::fuser::RowSamples::default();
    let limit = near_img.len();
    // At least 2 x 2 pixels: a lane not in view reads the pixels 0, 1, w and w + 1.
    if limit == 0 || w < 2 || h < 2 || data.len() < w * h || score_img.len() < w * h {
        return (0, counts);
    }
    let (data, score_img) = (&data[..w * h], &score_img[..w * h]);
    // Below NOT_IN_VIEW: a code in view (at most `last32`) is then a footprint `inside`.
    let Some(last32) = u32::try_from(limit - 1).ok().filter(|&l| l < super::align::NOT_IN_VIEW) else { return (0, counts) };
    let n = qu.len().min(qv.len()).min(qd.len()).min(qx.len()).min(qy.len());
    let n = n.min(value.len()).min(score.len()).min(fl.len());
    let m = 8 * (n / 8);
    let (depth_of, footprint_of) = (DepthCoefficients::new(rot, t), FootprintCoefficients::new(camera));
    let super::fuser::SampleStep { tol, thr, seen_flag, high_flag, .. } = step;
    let (tol0, tol1, thr_v) = (_mm256_set1_ps(tol.0), _mm256_set1_ps(tol.1), _mm256_set1_ps(thr));
    let (nan, abs_mask, inf) = (_mm256_set1_ps(f32::NAN), _mm256_set1_ps(f32::from_bits(0x7fff_ffff)), _mm256_set1_ps(f32::INFINITY));
    let last_v = _mm256_set1_epi32(last32 as i32);
    // The image's width, and its last column and row, as f32 (exact: below 2^24, as the codes).
    let (wf, umax, vmax) = (_mm256_set1_ps(w as f32), _mm256_set1_ps((w - 1) as f32), _mm256_set1_ps((h - 1) as f32));
    let (mut n_seen, mut n_occluded, mut n_high) = (_mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256());
    let points = qd[..m].chunks_exact(8).zip(qx[..m].chunks_exact(8).zip(qy[..m].chunks_exact(8)));
    let groups = qu[..m].chunks_exact(8).zip(qv[..m].chunks_exact(8)).zip(points);
    let outs = value[..m].chunks_exact_mut(8).zip(score[..m].chunks_exact_mut(8).zip(fl[..m].chunks_exact_mut(8)));
    for (((u, v), z), (value, (score, fl))) in groups.zip(outs) {
        let (Ok(fl), Ok(u), Ok(v)) = (<&mut [u8; 8]>::try_from(fl), <&[f32; 8]>::try_from(u), <&[f32; 8]>::try_from(v)) else { continue };
        let ((c, a, b), (u0, v0)) = footprint_of.with_corner(u, v);
        let clamped = _mm256_min_epu32(c, last_v);
        let in_view = _mm256_castsi256_ps(_mm256_cmpeq_epi32(clamped, c));
        // The top-left pixel (0, 0 where not in view: and with the mask) and whether the
        // footprint reaches the last column or row (whose neighbours are clamped).
        let (u0, v0) = (_mm256_and_ps(u0, in_view), _mm256_and_ps(v0, in_view));
        let edge = _mm256_or_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(u0, umax), _mm256_cmp_ps::<_CMP_GE_OQ>(v0, vmax));
        let i00 = _mm256_cvttps_epi32(_mm256_add_ps(_mm256_mul_ps(v0, wf), u0));
        let z = depth_of.of(z);
        // The nearest depths and the footprints' pixels d00, d01, d10, d11 and s00, ..., one
        // plane per value.
        let (near, [d00, d01, d10, d11], [s00, s01, s10, s11]) = match window_of(in_view, edge, (i00, c), (w, w * h, limit)) {
            // Every footprint's top-left pixel (and nearest depth) within 8 values of the first
            // lane's: one load and one lane permute per plane.
            Some(((base, off), (base_c, off_c))) => {
                #[allow(unsafe_code)]
                // SAFETY: `window_of` checked base + w + 9 <= w * h (the last read is base + w + 1
                // + 7 of `data` and `score_img`, both w * h long) and base_c + 8 <= limit
                // (`near_img`'s length).
                unsafe {
                    let plane = |p: *const f32, k: usize, off: __m256i| _mm256_permutevar8x32_ps(_mm256_loadu_ps(p.add(k)), off);
                    let (pd, ps) = (data.as_ptr().add(base), score_img.as_ptr().add(base));
                    (
                        plane(near_img.as_ptr(), base_c, off_c),
                        [plane(pd, 0, off), plane(pd, 1, off), plane(pd, w, off), plane(pd, w + 1, off)],
                        [plane(ps, 0, off), plane(ps, 1, off), plane(ps, w, off), plane(ps, w + 1, off)],
                    )
                }
            }
            None => {
                let (mut idx, mut code) = ([0u32; 8], [0u32; 8]);
                let mut near = [0.0f32; 8];
                #[allow(unsafe_code)]
                // SAFETY: `idx` and `code` hold exactly the 8 u32 each store writes. Each code is
                // clamped to limit - 1 and near_img has `limit` values.
                unsafe {
                    _mm256_storeu_si256(idx.as_mut_ptr().cast(), i00);
                    _mm256_storeu_si256(code.as_mut_ptr().cast(), clamped);
                    for (near, &c) in near.iter_mut().zip(&code) {
                        *near = *near_img.get_unchecked(c as usize);
                    }
                }
                // Per lane k (k < 4) and k + 4, the footprints' pixels `[p00, p01, p10, p11]` of the
                // intensity (`dr`) and the score (`sr`) image, lane k in the low 128 bits.
                let (dr, sr) = if _mm256_movemask_ps(edge) == 0 {
                    #[allow(unsafe_code)]
                    // SAFETY: without an edge lane, each lane's top-left pixel is 0 (not in view) or
                    // (u0, v0) with u0 <= w - 2 and v0 <= h - 2 (in view: a code below NOT_IN_VIEW is
                    // `inside`, whole u0, v0 from 0; not on the last column or row): i00 + w + 1 <=
                    // w * h - 1 (with w, h >= 2 also for i00 = 0), so the two f32 each 64-bit read
                    // takes at i00 and i00 + w lie in `data` and `score_img` (unaligned reads:
                    // `_mm_loadl_epi64` and `read_unaligned`).
                    unsafe {
                        // The four pixels of the footprint at top-left `i` of an image: two f32 from i,
                        // two from i + w.
                        macro_rules! quad {
                            ($p:expr, $i:expr) => {{
                                let top = _mm_loadl_epi64($p.as_ptr().add($i).cast());
                                let bottom = std::ptr::read_unaligned($p.as_ptr().add($i + w).cast::<i64>());
                                _mm_castsi128_ps(_mm_insert_epi64::<1>(top, bottom))
                            }};
                        }
                        macro_rules! lanes {
                            ($p:expr) => {
                                [
                                    _mm256_set_m128(quad!($p, idx[4] as usize), quad!($p, idx[0] as usize)),
                                    _mm256_set_m128(quad!($p, idx[5] as usize), quad!($p, idx[1] as usize)),
                                    _mm256_set_m128(quad!($p, idx[6] as usize), quad!($p, idx[2] as usize)),
                                    _mm256_set_m128(quad!($p, idx[7] as usize), quad!($p, idx[3] as usize)),
                                ]
                            };
                        }
                        (lanes!(data), lanes!(score_img))
                    }
                } else {
                    edge_quads((data, score_img), (w, h), (u0, v0))
                };
                #[allow(unsafe_code)]
                // SAFETY: `near` holds exactly the 8 f32 the load reads.
                let near = unsafe { _mm256_loadu_ps(near.as_ptr()) };
                (near, quads_to_planes(dr), quads_to_planes(sr))
            }
        };
        let margin = _mm256_add_ps(tol0, _mm256_mul_ps(tol1, z));
        let visible = _mm256_cmp_ps::<_CMP_LE_OQ>(z, _mm256_add_ps(near, margin));
        macro_rules! bilinear {
            ($p00:expr, $p01:expr, $p10:expr, $p11:expr) => {{
                let top = _mm256_add_ps($p00, _mm256_mul_ps(a, _mm256_sub_ps($p01, $p00)));
                let bottom = _mm256_add_ps($p10, _mm256_mul_ps(a, _mm256_sub_ps($p11, $p10)));
                _mm256_add_ps(top, _mm256_mul_ps(b, _mm256_sub_ps(bottom, top)))
            }};
        }
        let x = bilinear!(d00, d01, d10, d11);
        let sx = bilinear!(s00, s01, s10, s11);
        let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(x, abs_mask), inf);
        let seen = _mm256_and_ps(_mm256_and_ps(in_view, visible), finite);
        #[allow(unsafe_code)]
        // SAFETY: `value` and `score` hold exactly the 8 f32 each store writes.
        unsafe {
            _mm256_storeu_ps(value.as_mut_ptr(), _mm256_blendv_ps(nan, x, seen));
            _mm256_storeu_ps(score.as_mut_ptr(), _mm256_blendv_ps(nan, sx, seen));
        }
        let high = _mm256_and_ps(seen, _mm256_cmp_ps::<_CMP_GT_OQ>(sx, thr_v));
        let (ms, mh) = (_mm256_movemask_ps(seen) as usize & 0xff, _mm256_movemask_ps(high) as usize & 0xff);
        let bits = (LANE_BYTES[ms] * seen_flag as u64) | (LANE_BYTES[mh] * high_flag as u64);
        *fl = (u64::from_le_bytes(*fl) | bits).to_le_bytes();
        // Counted per lane: minus the all-ones masks.
        n_seen = _mm256_sub_epi32(n_seen, _mm256_castps_si256(seen));
        n_occluded = _mm256_sub_epi32(n_occluded, _mm256_castps_si256(_mm256_andnot_ps(visible, in_view)));
        n_high = _mm256_sub_epi32(n_high, _mm256_castps_si256(high));
    }
    counts.seen = lane_total(n_seen);
    counts.occluded = lane_total(n_occluded);
    counts.high = lane_total(n_high);
    (m, counts)
}

/// One RGB row's points as the sample kernels read them, to compute their depths along a target
/// camera's axis: the depths and the two ray components (`TargetCamera::depth_row`'s inputs), and
/// that camera's third rotation row and translation.
pub(super) type RowDepth<'a> = ((&'a [f32], &'a [f32], &'a [f32]), ([f32; 3], f32));

/// [`RowDepth`]'s coefficients in registers.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct DepthCoefficients {
    r: [std::arch::x86_64::__m256; 3],
    t: std::arch::x86_64::__m256,
}

#[cfg(target_arch = "x86_64")]
impl DepthCoefficients {
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn new(r: [f32; 3], t: f32) -> Self {
        use std::arch::x86_64::*;
        DepthCoefficients { r: [_mm256_set1_ps(r[0]), _mm256_set1_ps(r[1]), _mm256_set1_ps(r[2])], t: _mm256_set1_ps(t) }
    }

    /// The depths of 8 points given as (depth, ray x/z, ray y/z), 8 values each:
    /// `r[0] * (x * d) + (r[1] * (y * d) + (r[2] * d + t))`, each product added by one fused
    /// multiply-add, as `depth_row`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn of(&self, (d, (x, y)): (&[f32], (&[f32], &[f32]))) -> std::arch::x86_64::__m256 {
        use std::arch::x86_64::*;
        let (Ok(d), Ok(x), Ok(y)) = (<&[f32; 8]>::try_from(d), <&[f32; 8]>::try_from(x), <&[f32; 8]>::try_from(y)) else {
            return _mm256_set1_ps(f32::NAN);
        };
        #[allow(unsafe_code)]
        // SAFETY: each array holds exactly the 8 f32 its load reads.
        let (d, x, y) = unsafe { (_mm256_loadu_ps(d.as_ptr()), _mm256_loadu_ps(x.as_ptr()), _mm256_loadu_ps(y.as_ptr())) };
        let inner = _mm256_fmadd_ps(self.r[2], d, self.t);
        _mm256_fmadd_ps(self.r[0], _mm256_mul_ps(x, d), _mm256_fmadd_ps(self.r[1], _mm256_mul_ps(y, d), inner))
    }
}

/// The sum of the 8 u32 lanes of `v`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn lane_total(v: std::arch::x86_64::__m256i) -> usize {
    let mut lanes = [0u32; 8];
    #[allow(unsafe_code)]
    // SAFETY: `lanes` holds exactly the 8 u32 the store writes.
    unsafe {
        std::arch::x86_64::_mm256_storeu_si256(lanes.as_mut_ptr().cast(), v)
    };
    lanes.iter().map(|&x| x as usize).sum()
}

/// Per 8 footprint codes: each clamped to `last` (as `min(code, last)`) and, into `views`,
/// whether it was in range (`code <= last`); one vector compare for the 8 instead of a compare,
/// a flag store and a conditional move per code.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn clamp_codes(codes: &[u32], last: u32, views: &mut [bool]) -> [u32; 8] {
    use std::arch::x86_64::*;
    let mut out = [0u32; 8];
    let (Ok(codes), Ok(views)) = (<&[u32; 8]>::try_from(codes), <&mut [bool; 8]>::try_from(views)) else { return [last; 8] };
    #[allow(unsafe_code)]
    // SAFETY: `codes` and `out` are 8 u32 each: exactly what the unaligned 256-bit load and
    // store access.
    unsafe {
        let c = _mm256_loadu_si256(codes.as_ptr().cast());
        let clamped = _mm256_min_epu32(c, _mm256_set1_epi32(last as i32));
        _mm256_storeu_si256(out.as_mut_ptr().cast(), clamped);
        let in_range = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(clamped, c)));
        *views = LANE_FLAGS[in_range as usize & 0xff];
    }
    out
}

/// Per 8-bit lane mask, the 8 lanes as flags (lane k is bit k).
const LANE_FLAGS: [[bool; 8]; 256] = {
    let mut t = [[false; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let mut k = 0;
        while k < 8 {
            t[m][k] = (m >> k) & 1 == 1;
            k += 1;
        }
        m += 1;
    }
    t
};

/// Per 8-bit lane mask, the 8 lanes as bytes 0 or 1 (lane k is bit k of the mask, byte k of the
/// little-endian u64).
const LANE_BYTES: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut m = 0;
    while m < 256 {
        let mut k = 0;
        while k < 8 {
            t[m] |= (((m >> k) & 1) as u64) << (8 * k);
            k += 1;
        }
        m += 1;
    }
    t
};

/// The most keys [`sort_keys`] sorts with the AVX2 network (more go to `sort_unstable`).
pub(super) const SORT_NETWORK_KEYS: usize = 64;

/// Sorts `keys` ascending (the UV background's samples of one block, at most 64). Under AVX2
/// Batcher's bitonic network of 64 inputs ([`sort64_avx`]); otherwise, or for more than 64
/// keys, `sort_unstable`. Integers: both give the same list.
#[inline]
pub(super) fn sort_keys(simd: Simd, keys: &mut [i32]) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) && keys.len() <= SORT_NETWORK_KEYS {
        if keys.len() > 1 {
            #[allow(unsafe_code)]
            // SAFETY: `sort64_avx` requires only that the CPU supports AVX2 and FMA (which `use_avx2`
            // has just confirmed with `is_x86_feature_detected!`).
            unsafe {
                sort64_avx(keys)
            };
        }
        return;
    }
    keys.sort_unstable();
}

/// Where a stage of [`sort64_avx`] puts the smaller key of a pair first: everywhere, or where
/// the given bit of the row (lane) index is clear.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
enum Direction {
    Up,
    Row(usize),
    Lane(usize),
}

/// One stage of [`sort64_avx`]: compare-exchange of the rows that differ in bit `bit` of the
/// row index, lane by lane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn network_stage(rows: &mut [std::arch::x86_64::__m256i; 8], bit: usize, dir: Direction) {
    use std::arch::x86_64::*;
    for r in 0..8 {
        if r & (1 << bit) != 0 {
            continue;
        }
        let p = r | (1 << bit);
        let (lo, hi) = (_mm256_min_epi32(rows[r], rows[p]), _mm256_max_epi32(rows[r], rows[p]));
        let (first, second) = match dir {
            Direction::Up => (lo, hi),
            Direction::Row(s) if r & (1 << s) == 0 => (lo, hi),
            Direction::Row(_) => (hi, lo),
            // Descending in the lanes whose bit s is set: there the larger key first.
            Direction::Lane(0) => (_mm256_blend_epi32::<0xAA>(lo, hi), _mm256_blend_epi32::<0xAA>(hi, lo)),
            Direction::Lane(1) => (_mm256_blend_epi32::<0xCC>(lo, hi), _mm256_blend_epi32::<0xCC>(hi, lo)),
            Direction::Lane(_) => (_mm256_blend_epi32::<0xF0>(lo, hi), _mm256_blend_epi32::<0xF0>(hi, lo)),
        };
        rows[r] = first;
        rows[p] = second;
    }
}

/// The 8x8 transpose of eight rows of 8 i32 ([`transpose8`]; shuffles only).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn transpose8_i32(r: [std::arch::x86_64::__m256i; 8]) -> [std::arch::x86_64::__m256i; 8] {
    use std::arch::x86_64::*;
    transpose8(r.map(|x| _mm256_castsi256_ps(x))).map(|x| _mm256_castps_si256(x))
}

/// Sorts at most 64 keys ascending by Batcher's bitonic network of 64 inputs (21 stages of 32
/// compare-exchanges; missing inputs are `i32::MAX`, which sort last). The 64 inputs are 8
/// rows of 8 lanes: the stages on keys whose indices differ in bits 0-2 run with those bits
/// as the row index ("transposed"), the others on the rows transposed back, so that every
/// stage is whole-row `min` / `max` (and, where the direction depends on a lane, a blend).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn sort64_avx(keys: &mut [i32]) {
    use std::arch::x86_64::*;
    let n = keys.len().min(SORT_NETWORK_KEYS);
    let mut buf = [i32::MAX; SORT_NETWORK_KEYS];
    buf[..n].copy_from_slice(&keys[..n]);
    let mut t = [_mm256_setzero_si256(); 8];
    for (r, row) in t.iter_mut().zip(buf.chunks_exact(8)) {
        #[allow(unsafe_code)]
        // SAFETY: `row` holds exactly the 8 i32 the load reads.
        unsafe {
            *r = _mm256_loadu_si256(row.as_ptr().cast())
        };
    }
    // The inputs' order is arbitrary: read them as the transposed layout, where index i is at
    // row i % 8, lane i / 8. Stage (size 2^s, distance 2^d): keys i and i + 2^d (bit d of i
    // clear) in ascending order where bit s of i is clear, else descending (s = 6: ascending).
    for s in 1..=3 {
        for d in (0..s).rev() {
            network_stage(&mut t, d, if s < 3 { Direction::Row(s) } else { Direction::Lane(0) });
        }
    }
    for s in 4..=6 {
        // Rows as loaded: index i at row i / 8, lane i % 8.
        let mut r = transpose8_i32(t);
        for d in (3..s).rev() {
            network_stage(&mut r, d - 3, if s == 6 { Direction::Up } else { Direction::Row(s - 3) });
        }
        t = transpose8_i32(r);
        for d in (0..3).rev() {
            network_stage(&mut t, d, if s == 6 { Direction::Up } else { Direction::Lane(s - 3) });
        }
    }
    for (row, r) in buf.chunks_exact_mut(8).zip(transpose8_i32(t)) {
        #[allow(unsafe_code)]
        // SAFETY: `row` holds exactly the 8 i32 the store writes.
        unsafe {
            _mm256_storeu_si256(row.as_mut_ptr().cast(), r)
        };
    }
    keys[..n].copy_from_slice(&buf[..n]);
}

/// Merges up to three sorted lists of at most 64 keys each (the UV background's samples of a
/// row of three blocks) into `out` under AVX2 by bitonic merge networks ([`merge_rows_avx`]);
/// returns the number written, or `None` (nothing written) where AVX2 is not used, a list is
/// longer than 64 or `out` is too short: the caller merges them itself. The same sorted list.
#[inline]
pub(super) fn merge3_keys(simd: Simd, lists: [&[i32]; 3], out: &mut [i32]) -> Option<usize> {
    let n: usize = lists.iter().map(|l| l.len()).sum();
    if !use_avx2(simd) || lists.iter().any(|l| l.len() > SORT_NETWORK_KEYS) || out.len() < n {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    {
        #[allow(unsafe_code)]
        // SAFETY: `merge3_avx` requires only that the CPU supports AVX2 and FMA (which `use_avx2`
        // has just confirmed with `is_x86_feature_detected!`).
        unsafe {
            merge3_avx(lists, &mut out[..n])
        };
        Some(n)
    }
    #[cfg(not(target_arch = "x86_64"))]
    None
}

/// Loads at most 64 sorted keys as 8 rows (key i at row i / 8, lane i % 8), `i32::MAX` after
/// them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn load_padded(keys: &[i32], rows: &mut [std::arch::x86_64::__m256i]) {
    let mut buf = [i32::MAX; SORT_NETWORK_KEYS];
    let n = keys.len().min(SORT_NETWORK_KEYS);
    // A full list is read in place (no copy).
    let src: &[i32] = if n == SORT_NETWORK_KEYS {
        &keys[..n]
    } else {
        buf[..n].copy_from_slice(&keys[..n]);
        &buf
    };
    for (r, row) in rows.iter_mut().zip(src.chunks_exact(8)) {
        #[allow(unsafe_code)]
        // SAFETY: `row` holds exactly the 8 i32 the load reads.
        unsafe {
            *r = std::arch::x86_64::_mm256_loadu_si256(row.as_ptr().cast())
        };
    }
}

/// Bitonic merge of `rows` (16 or 32 rows of 8 keys, key i at row i / 8, lane i % 8) whose
/// two halves are each sorted ascending: the second half reversed (rows and lanes), then the
/// half-cleaners of distance `4 rows` ... 1 row as whole-row `min` / `max`, then those of
/// distance 4, 2, 1 keys on each group of 8 rows transposed. All ascending.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn merge_rows_avx<const R: usize>(rows: &mut [std::arch::x86_64::__m256i; R]) {
    use std::arch::x86_64::*;
    let reverse = _mm256_setr_epi32(7, 6, 5, 4, 3, 2, 1, 0);
    let half = R / 2;
    for r in 0..half / 2 {
        let (a, b) = (rows[half + r], rows[R - 1 - r]);
        rows[half + r] = _mm256_permutevar8x32_epi32(b, reverse);
        rows[R - 1 - r] = _mm256_permutevar8x32_epi32(a, reverse);
    }
    for shift in (0..R.trailing_zeros()).rev() {
        let dist = 1 << shift;
        for p in 0..half {
            // The p-th pair: row r with bit `shift` clear and row r + dist.
            let r = ((p >> shift) << (shift + 1)) | (p & (dist - 1));
            let (a, b) = (rows[r], rows[r + dist]);
            rows[r] = _mm256_min_epi32(a, b);
            rows[r + dist] = _mm256_max_epi32(a, b);
        }
    }
    for g in 0..R / 8 {
        let mut t = [_mm256_setzero_si256(); 8];
        t.copy_from_slice(&rows[8 * g..8 * g + 8]);
        let mut t = transpose8_i32(t);
        for bit in (0..3).rev() {
            network_stage(&mut t, bit, Direction::Up);
        }
        rows[8 * g..8 * g + 8].copy_from_slice(&transpose8_i32(t));
    }
}

/// [`merge3_keys`] under AVX2: `out` holds exactly the lists' total length.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn merge3_avx(lists: [&[i32]; 3], out: &mut [i32]) {
    use std::arch::x86_64::*;
    let mut rows = [_mm256_setzero_si256(); 32];
    load_padded(lists[0], &mut rows[..8]);
    load_padded(lists[1], &mut rows[8..16]);
    let mut ab = [_mm256_setzero_si256(); 16];
    ab.copy_from_slice(&rows[..16]);
    merge_rows_avx(&mut ab);
    let merged: &[__m256i] = if lists[2].is_empty() {
        &ab
    } else {
        rows[..16].copy_from_slice(&ab);
        load_padded(lists[2], &mut rows[16..24]);
        rows[24..].fill(_mm256_set1_epi32(i32::MAX));
        merge_rows_avx(&mut rows);
        &rows
    };
    let mut buf = [0i32; 4 * SORT_NETWORK_KEYS];
    for (chunk, r) in buf.chunks_exact_mut(8).zip(merged) {
        #[allow(unsafe_code)]
        // SAFETY: `chunk` holds exactly the 8 i32 the store writes.
        unsafe {
            _mm256_storeu_si256(chunk.as_mut_ptr().cast(), *r)
        };
    }
    let n = out.len().min(buf.len());
    out[..n].copy_from_slice(&buf[..n]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random sequence of keys (xorshift) in `[-modulus / 2, modulus / 2)`.
    fn random_keys(seed: u64, n: usize, modulus: i64) -> Vec<i32> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s as i64).rem_euclid(modulus) - modulus / 2) as i32
            })
            .collect()
    }

    #[test]
    fn the_row_splat_keeps_the_nearest_depth_per_pixel_as_point_by_point() {
        // A 40 x 3 buffer and its sink; rows of points: runs along consecutive pixels (some
        // from the last pixels of the buffer), repeats of a pixel, jumps, points at the sink.
        let len = 40 * 3 + 1;
        let mut idx: Vec<u32> = (0..8).chain(3..11).chain(112..120).collect(); // runs; the last ends at the last pixel
        idx.extend([113, 114, 115, 116, 117, 118, 119, 120]); // the sink last: point by point
        idx.extend([5, 5, 6, 7, 7, 8, 9, 10]); // a repeat
        idx.extend([20, 22, 24, 26, 28, 30, 32, 34]); // every other pixel
        idx.extend([120; 8]); // all at the sink
        for k in 0..40 {
            idx.extend((0..8).map(|j| (40 + k + j) as u32)); // many runs in a row (after misses)
        }
        idx.extend([7, 8, 9]); // a tail
        let keys = random_keys(7, idx.len(), 1 << 20);
        let z: Vec<f32> = keys.iter().map(|&k| 0.5 + (k.unsigned_abs() % 4096) as f32 / 1024.0).collect();
        let mut want = vec![f32::INFINITY; len];
        want[3] = 1.0; // a depth already there, nearer than some points
        let mut got = want.clone();
        for (&i, &z) in idx.iter().zip(&z) {
            let d = &mut want[i as usize];
            *d = if z < *d { z } else { *d };
        }
        #[allow(unsafe_code)]
        // SAFETY: every index is below len.
        let done = unsafe { splat_row(Simd::Avx2, &mut got, &idx, &z) };
        if done {
            assert_eq!(got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), want.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        } else {
            assert!(!Simd::Avx2.effective().eq(&Simd::Avx2));
        }
        #[allow(unsafe_code)]
        // SAFETY: as above.
        let baseline = unsafe { splat_row(Simd::Baseline, &mut got, &idx, &z) };
        assert!(!baseline, "the baseline leaves the row to the caller");
    }

    #[test]
    fn the_merge_network_merges_like_sort_unstable() {
        for (na, nb, nc) in [(0, 0, 0), (64, 64, 64), (64, 64, 0), (1, 0, 5), (37, 64, 12), (16, 16, 16), (63, 1, 64), (0, 64, 64)] {
            for (seed, modulus) in [(1u64, 1i64 << 32), (2, 7), (3, 2)] {
                let mut lists: Vec<Vec<i32>> =
                    [na, nb, nc].iter().enumerate().map(|(i, &n)| random_keys(seed * 10 + i as u64, n, modulus)).collect();
                for l in &mut lists {
                    l.sort_unstable();
                }
                let mut want = lists.concat();
                want.sort_unstable();
                let mut got = vec![0; want.len()];
                match merge3_keys(Simd::Avx2, [&lists[0], &lists[1], &lists[2]], &mut got) {
                    Some(n) => assert_eq!((n, &got), (want.len(), &want), "{na} {nb} {nc}, modulus = {modulus}"),
                    None => assert!(!Simd::Avx2.effective().eq(&Simd::Avx2)),
                }
                assert_eq!(merge3_keys(Simd::Baseline, [&lists[0], &lists[1], &lists[2]], &mut got), None);
            }
        }
    }

    #[test]
    fn the_sort_network_sorts_like_sort_unstable_for_every_length_with_and_without_ties() {
        for simd in [Simd::Avx2, Simd::Baseline] {
            for n in 0..=SORT_NETWORK_KEYS + 3 {
                for (seed, modulus) in [(1u64, 1i64 << 32), (2, 7), (3, 2), (4, 1 << 20)] {
                    let mut got = random_keys(seed * 1000 + n as u64, n, modulus);
                    if n % 5 == 0 && n > 0 {
                        got[0] = i32::MAX;
                        got[n - 1] = i32::MIN;
                    }
                    let mut want = got.clone();
                    want.sort_unstable();
                    sort_keys(simd, &mut got);
                    assert_eq!(got, want, "{simd:?}, n = {n}, modulus = {modulus}");
                }
            }
        }
    }

    #[test]
    fn the_vector_unprojection_gives_the_scalar_bits() {
        let n = 45;
        let depth: Vec<f32> = (0..n)
            .map(|k| match k % 9 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                2 => -0.5,
                3 => 0.0,
                4 => 0.1,
                5 => 12.0,
                _ => 0.3 + 0.17 * k as f32,
            })
            .collect();
        let ray_x: Vec<f32> = (0..n).map(|k| if k == 13 { f32::NAN } else { -0.6 + 0.03 * k as f32 }).collect();
        let ray_y: Vec<f32> = (0..n).map(|k| 0.4 - 0.02 * k as f32).collect();
        let bounds = super::super::fuser::valid_depth_bounds(0.1, 10.0);
        for len in [0, 7, 8, 16, 45] {
            let mut want = (vec![0.0f32; len], vec![[0.0f32; 3]; len], vec![7u8; len]);
            super::super::fuser::unproject_pixels(
                &depth[..len],
                (&ray_x[..len], &ray_y[..len]),
                bounds,
                (&mut want.0, &mut want.1, &mut want.2),
            );
            let mut got = (vec![0.0f32; len], vec![[0.0f32; 3]; len], vec![7u8; len]);
            let done =
                unproject_row(Simd::Avx2, &depth[..len], (&ray_x[..len], &ray_y[..len]), bounds, (&mut got.0, &mut got.1, &mut got.2));
            assert!(done.is_multiple_of(8) && done <= len);
            let (z, p, f) = (&mut got.0[done..], &mut got.1[done..], &mut got.2[done..]);
            super::super::fuser::unproject_pixels(&depth[done..len], (&ray_x[done..len], &ray_y[done..len]), bounds, (z, p, f));
            let bits = |z: &[f32], p: &[[f32; 3]]| {
                (z.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), p.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            assert_eq!(bits(&got.0, &got.1), bits(&want.0, &want.1), "len {len}");
            assert_eq!(got.2, want.2, "len {len}");
            assert_eq!(
                unproject_row(Simd::Baseline, &depth[..len], (&ray_x[..len], &ray_y[..len]), bounds, (&mut got.0, &mut got.1, &mut got.2)),
                0
            );
        }
        assert_eq!(depth.iter().filter(|&&z| z >= bounds.0 && z <= bounds.1).count(), 5 * 3 + 5, "valid depths in the test row");
    }

    #[test]
    fn both_paths_gather_the_same_planes() {
        let texels: Vec<[f32; 8]> = (0..29).map(|k| std::array::from_fn(|j| (k * 8 + j) as f32 * 0.5 - 3.0)).collect();
        // In view, past the end (masked: any pixel may be read), and the last codes.
        let code: Vec<u32> = (0..37u32).map(|k| [k % 29, 28, 3, u32::MAX, 22, 23, 7][k as usize % 7]).collect();
        for n in [0, 5, 8, 16, 37] {
            let mut want_t = ([false; 40], [[f32::NAN; 40]; 8]);
            for simd in [Simd::Baseline, Simd::Avx2] {
                let (mut in_view, mut planes) = ([false; 40], [[f32::NAN; 40]; 8]);
                gather_texels(simd, &texels, &code[..n], &mut in_view, &mut planes);
                for k in 0..n {
                    let c = code[k] as usize;
                    assert_eq!(in_view[k], c < texels.len(), "{simd:?} n={n} k={k}");
                    if c < texels.len() {
                        assert!((0..8).all(|j| planes[j][k].to_bits() == texels[c][j].to_bits()), "{simd:?} n={n} k={k}");
                    }
                }
                assert!(planes.iter().all(|p| p[n..].iter().all(|x| x.is_nan())), "{simd:?} n={n}: past the codes");
                // Both paths give the same planes, masked points included.
                if simd == Simd::Baseline {
                    want_t = (in_view, planes);
                } else {
                    let bits = |p: &[[f32; 40]; 8]| p.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert!(want_t.0 == in_view && bits(&want_t.1) == bits(&planes), "n={n}");
                }
            }
        }
    }

    #[test]
    fn the_uv_gather_reads_the_clamped_footprints_pixels() {
        let (w, h) = (7usize, 5usize);
        let data: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 29) as f32 * 0.5 + 280.0).collect();
        let score: Vec<f32> = (0..w * h).map(|i| ((i * 11) % 13) as f32 - 6.0).collect();
        let near_img: Vec<f32> = (0..(w + 1) * h).map(|k| 1.0 + k as f32 * 0.25).collect();
        // Every top-left pixel of the image (the padding column included: not a footprint, but
        // in range) and NOT_IN_VIEW.
        let code: Vec<u32> = (0..(w + 1) * h).map(|c| c as u32).chain([super::super::align::NOT_IN_VIEW]).collect();
        for block in code.chunks(16) {
            let (mut in_view, mut near, mut planes) = ([false; 16], [f32::NAN; 16], [[f32::NAN; 16]; 8]);
            gather_pairs((&near_img, (&data, &score), (w, h)), block, (&mut in_view, &mut near), &mut planes);
            for (k, &c) in block.iter().enumerate() {
                assert_eq!(in_view[k], (c as usize) < near_img.len(), "code {c}");
                let Some(fp) = super::super::align::Footprint::from_code(c, w, h, 0.0, 0.0) else { continue };
                let [i00, i01, i10, i11] = fp.idx;
                let want = [data[i00], score[i00], data[i01], score[i01], data[i10], score[i10], data[i11], score[i11]];
                assert_eq!(near[k], near_img[c as usize], "code {c}");
                assert!((0..8).all(|j| planes[j][k].to_bits() == want[j].to_bits()), "code {c}");
            }
        }
    }

    /// A row kernel with a division, a square root and a minimum.
    #[inline(always)]
    fn row(x: &[f32], out: &mut [f32]) {
        for (o, &v) in out.iter_mut().zip(x) {
            *o = (v * v + 3.0).sqrt() / (v + 0.5) - v.min(2.0);
        }
    }

    dispatch! {
        /// [`row`] on `simd`.
        fn row_on(x: &[f32], out: &mut [f32]) = row;
    }

    #[test]
    fn both_paths_compute_the_same_row() {
        let x: Vec<f32> = (0..1003).map(|i| (i as f32 * 0.37).sin() * 50.0 + 1e-3).collect();
        let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        row_on(Simd::Baseline, &x, &mut a);
        row_on(Simd::Avx2, &x, &mut b);
        assert_eq!(a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), b.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert_eq!(Simd::Baseline.effective(), Simd::Baseline);
    }
}

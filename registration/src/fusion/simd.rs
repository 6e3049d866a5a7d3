//! Runtime dispatch of the fuser's row kernels to AVX2.
//!
//! The workspace builds for baseline x86-64 (SSE2, 4 f32 lanes). Where the CPU has AVX2, [`run`]
//! executes a kernel inside a `#[target_feature(enable = "avx2")]` function, so that the
//! compiler vectorises the kernel's loops over 8 lanes. FMA is *not* enabled: Rust never
//! contracts `a * b + c`, and every other f32 operation (add, mul, div, sqrt, compare, min)
//! rounds the same in SSE2 and AVX2, so both paths give the same results bit for bit
//! (asserted by `registration/tests/fusion_simd.rs`).
//!
//! [`Simd::detect`] picks AVX2 when the CPU has it, unless the environment variable
//! `SPECTRAMAP_SIMD=baseline` forces the baseline path (for comparisons; any other value, or
//! none, means "the best available"). `Fuser::set_simd` overrides the choice per fuser.

/// The instruction set the row kernels run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simd {
    /// The build's target (baseline x86-64: SSE2), on every CPU.
    Baseline,
    /// AVX2 (8 f32 lanes), used only where the CPU has it (otherwise as `Baseline`).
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
    /// where the CPU lacks AVX2).
    pub fn effective(self) -> Simd {
        match self {
            Simd::Avx2 if avx2_available() => Simd::Avx2,
            _ => Simd::Baseline,
        }
    }
}

/// Whether this CPU has AVX2 (cached by the standard library after the first call).
#[inline]
fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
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
/// inlined into a `#[target_feature(enable = "avx2")]` function where [`use_avx2`] allows it,
/// and as built otherwise. (A kernel passed as a closure to one generic AVX2 function would
/// not do: the optimiser may leave a large closure out of line, compiled without AVX2.)
macro_rules! dispatch {
    ($(#[$doc:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $kernel:path;) => {
        $(#[$doc])*
        #[inline]
        pub(super) fn $name(simd: Simd, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $kernel($($arg),*)
                }
                if use_avx2(simd) {
                    #[allow(unsafe_code)]
                    // SAFETY: `avx2` requires only that the CPU supports AVX2, which `use_avx2`
                    // has just confirmed with `is_x86_feature_detected!("avx2")`.
                    let r = unsafe { avx2($($arg),*) };
                    return r;
                }
            }
            $kernel($($arg),*)
        }
    };
}

dispatch! {
    /// Pass A over one band of RGB rows: [`super::fuser::pass_a_band`].
    fn pass_a_band(band: super::fuser::PassABand<'_>) = super::fuser::pass_a_band;
}

dispatch! {
    /// Pass B over a few RGB rows: [`super::fuser::pass_b_rows`].
    fn pass_b_rows(job: super::fuser::PassBRows<'_>) -> super::fuser::Counts = super::fuser::pass_b_rows;
}

dispatch! {
    /// Whether every value is finite: [`super::uv_preprocess::all_finite`].
    fn all_finite(x: &[f32]) -> bool = super::uv_preprocess::all_finite;
}

dispatch! {
    /// Horizontal box sums of UV rows: [`super::uv_preprocess::box_rows`].
    fn box_rows(src: &[f32], dst: &mut [f32], width: usize, r: usize) = super::uv_preprocess::box_rows;
}

dispatch! {
    /// Vertical box sums of UV rows: [`super::uv_preprocess::box_columns`].
    fn box_columns(hsum: &[f32], box_n: &[f32], rows: (usize, usize), r: usize, out: &mut [f32]) = super::uv_preprocess::box_columns;
}

dispatch! {
    /// Column accumulators of one UV block row: [`super::uv_preprocess::column_sums`].
    fn column_sums(block_rows: &[f32], width: usize, columns: &mut [f32]) = super::uv_preprocess::column_sums;
}

dispatch! {
    /// Sharpened, normalised UV score rows: [`super::uv_preprocess::score_rows`].
    fn score_rows(job: super::uv_preprocess::ScoreRows<'_>, out: &mut [f32]) = super::uv_preprocess::score_rows;
}

dispatch! {
    /// Footprint minimum of z-buffer rows: [`super::visibility::min_quads`].
    fn min_quads(depths: &[f32], at: (usize, usize, usize), out: &mut [f32]) = super::visibility::min_quads;
}

dispatch! {
    /// Horizontal farthest-depth filter: [`super::visibility::max_rows`].
    fn max_rows(depths: &[f32], width: usize, window: (usize, usize), out: &mut [f32]) = super::visibility::max_rows;
}

dispatch! {
    /// Vertical farthest-depth filter: [`super::visibility::max_columns`].
    fn max_columns(rows: &[f32], at: (usize, usize), window: (usize, usize), out: &mut [f32]) = super::visibility::max_columns;
}

/// Lanes of a row of [`transpose_rows`].
pub(super) const ROW_LANES: usize = 8;

/// Transposes `rows` (one `[f32; 8]` per point) into the planes of `planes` (plane `j` gets
/// element `j` of every row, `planes[j][k] = rows[k][j]`, for `k < rows.len() <= N`): pass B's
/// footprints turned from one load per point into one plane per value, so that the arithmetic
/// reads them with plain vector loads. Under AVX2 eight rows at a time by 24 shuffles (the
/// vectoriser's own transposition of the array-of-rows loads took about three times as many);
/// a copy, so both paths give the same planes bit for bit.
#[inline]
pub(super) fn transpose_rows<const N: usize>(simd: Simd, rows: &[[f32; ROW_LANES]], planes: &mut [[f32; N]; ROW_LANES]) {
    let n = rows.len().min(N);
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if use_avx2(simd) {
        #[allow(unsafe_code)]
        // SAFETY: `transpose8_avx` requires only that the CPU supports AVX2 (which `use_avx2`
        // has just confirmed with `is_x86_feature_detected!("avx2")`).
        unsafe {
            done = transpose8_avx(&rows[..n], planes)
        };
    }
    for (k, row) in rows[..n].iter().enumerate().skip(done) {
        for (plane, &x) in planes.iter_mut().zip(row) {
            plane[k] = x;
        }
    }
}

/// [`transpose_rows`] for the first multiple of 8 rows under AVX2; returns how many it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn transpose8_avx<const N: usize>(rows: &[[f32; ROW_LANES]], planes: &mut [[f32; N]; ROW_LANES]) -> usize {
    use std::arch::x86_64::*;
    let groups = rows.len().min(N) / 8;
    for g in 0..groups {
        let (first, rows) = (8 * g, &rows[8 * g..8 * g + 8]);
        #[allow(unsafe_code)]
        // SAFETY: each load reads the 8 f32 of one row (`rows` has 8 of them); each store
        // writes 8 f32 at `first..first + 8` of a plane, within its N (first + 8 <= rows.len() <= N).
        unsafe {
            let r = [
                _mm256_loadu_ps(rows[0].as_ptr()),
                _mm256_loadu_ps(rows[1].as_ptr()),
                _mm256_loadu_ps(rows[2].as_ptr()),
                _mm256_loadu_ps(rows[3].as_ptr()),
                _mm256_loadu_ps(rows[4].as_ptr()),
                _mm256_loadu_ps(rows[5].as_ptr()),
                _mm256_loadu_ps(rows[6].as_ptr()),
                _mm256_loadu_ps(rows[7].as_ptr()),
            ];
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
            let columns = [
                _mm256_permute2f128_ps::<0x20>(u0, u4),
                _mm256_permute2f128_ps::<0x20>(u1, u5),
                _mm256_permute2f128_ps::<0x20>(u2, u6),
                _mm256_permute2f128_ps::<0x20>(u3, u7),
                _mm256_permute2f128_ps::<0x31>(u0, u4),
                _mm256_permute2f128_ps::<0x31>(u1, u5),
                _mm256_permute2f128_ps::<0x31>(u2, u6),
                _mm256_permute2f128_ps::<0x31>(u3, u7),
            ];
            for (plane, c) in planes.iter_mut().zip(columns) {
                _mm256_storeu_ps(plane[first..first + 8].as_mut_ptr(), c);
            }
        }
    }
    8 * groups
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_paths_transpose_rows_alike() {
        let rows: Vec<[f32; 8]> = (0..37).map(|k| std::array::from_fn(|j| (k * 8 + j) as f32 * 0.5 - 3.0)).collect();
        for n in [0, 5, 8, 16, 37] {
            for simd in [Simd::Baseline, Simd::Avx2] {
                let mut planes = [[f32::NAN; 40]; 8];
                transpose_rows(simd, &rows[..n], &mut planes);
                for k in 0..n {
                    for j in 0..8 {
                        assert_eq!(planes[j][k].to_bits(), rows[k][j].to_bits(), "{simd:?} n={n} ({k}, {j})");
                    }
                }
                assert!(planes.iter().all(|p| p[n..].iter().all(|x| x.is_nan())), "{simd:?} n={n}: wrote past the rows");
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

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

#[cfg(test)]
mod tests {
    use super::*;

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

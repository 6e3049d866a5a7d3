//! UV preprocessing, at the UV camera's resolution, for weak and noisy indoor UV:
//! 1. denoise with a small box filter (raw UV is shot-noise limited: a few counts of signal on
//!    a ~2 count noise floor, so the paper's Laplacian on the raw image only amplifies noise),
//! 2. the paper's Laplacian sharpening, on the denoised image, `S = D - w * laplacian(D)`,
//! 3. a robust local background: a low percentile of D over the 3x3 blocks of `block_px` around
//!    a pixel (a trace covering less than the rest of that window does not raise it),
//!    interpolated bilinearly between block centres,
//! 4. the frame's noise model sigma^2 = gain * level + read^2, fitted to the per-block variance
//!    of horizontal pixel differences against the block mean (blocks inflated by edges are
//!    rejected and the fit repeated),
//! 5. the score `(S - background) / (sigma(background) * g)`, g being the std of the response
//!    of steps 1-2 to unit white noise: a z-score in units of the background's noise.
//!
//! O(pixels), no per-frame allocation, deterministic (every pixel and block is computed by one
//! task in a fixed order, whatever the thread count). The inner loops are branch-free over rows
//! (NaN pixels masked, not skipped) so that the compiler vectorises them.

use rayon::prelude::*;
use std::sync::Mutex;

use super::config::{UvNormalisation, UvPreprocessConfig};
use super::simd::{self, Simd};

/// A block whose variance exceeds this multiple of the first noise fit is left out of the second.
const NOISE_FIT_OUTLIER_RATIO: f64 = 2.0;

/// Rows of the UV image per parallel task.
const ROWS_PER_TASK: usize = 16;

/// Per rayon thread one buffer of [`UvPreprocessor`]'s band box sums, each behind an
/// (uncontended) lock; a clone has fresh buffers of the same sizes.
#[derive(Debug)]
struct BandScratch(Vec<Mutex<Vec<f32>>>);

impl BandScratch {
    /// `threads` (at least one) buffers of `len` values.
    fn new(threads: usize, len: usize) -> Self {
        BandScratch((0..threads.max(1)).map(|_| Mutex::new(vec![0.0; len])).collect())
    }
}

impl Clone for BandScratch {
    fn clone(&self) -> Self {
        let len = |m: &Mutex<Vec<f32>>| m.lock().map(|v| v.len()).unwrap_or_else(|e| e.into_inner().len());
        BandScratch(self.0.iter().map(|m| Mutex::new(vec![0.0; len(m)])).collect())
    }
}

/// The frame's UV noise model: variance (counts^2) = `gain` * level (counts) + `read_var`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UvNoiseModel {
    /// Shot-noise gain, counts per count of signal (variance per count of level).
    pub gain: f32,
    /// Level-independent variance (read noise squared), counts^2.
    pub read_var: f32,
}

impl UvNoiseModel {
    /// The noise std of one raw pixel at `level` counts.
    #[inline]
    pub fn sigma(&self, level: f32) -> f32 {
        (self.gain * level.max(0.0) + self.read_var).max(0.0).sqrt()
    }
}

/// Denoises, sharpens and normalises UV images of one size into a score image (reusing its
/// buffers).
#[derive(Debug, Clone)]
pub struct UvPreprocessor {
    config: UvPreprocessConfig,
    width: usize,
    height: usize,
    grid_w: usize,
    grid_h: usize,
    /// Horizontal box pass: per pixel, the sum of the finite raw values of its row window and
    /// (only for images with NaN pixels) their number.
    hsum: Vec<f32>,
    hcnt: Vec<f32>,
    /// Per rayon thread, for images without NaN: one task's horizontal box sums (its rows and
    /// the `r` rows either side), made and read back while in the thread's cache instead of a
    /// whole-image `hsum` written and read again from memory.
    band_hsum: BandScratch,
    /// Per column: the number of pixels of its clipped horizontal box window.
    box_n: Vec<f32>,
    /// The denoised image D (row-major, UV counts).
    den: Vec<f32>,
    /// Per block: mean raw level, variance of one raw pixel
    /// (from horizontal differences), and the number of differences.
    block_level: Vec<f32>,
    block_var: Vec<f32>,
    block_n: Vec<u32>,
    /// Per block row: four column accumulators of the block statistics (`width` each).
    columns: Vec<f32>,
    /// Per block: its denoised samples as sorted [`order_key`]s (`scratch_len` each, `block_k`
    /// of them valid).
    samples: Vec<i32>,
    block_k: Vec<u32>,
    scratch_len: usize,
    /// Per block: the sorted samples of it and its left and right neighbours
    /// (`3 * scratch_len` each, `hmerged_n` of them valid).
    hmerged: Vec<i32>,
    hmerged_n: Vec<u32>,
    /// Per grid row: scratch for merging three blocks.
    scratch: Vec<i32>,
    /// Per block centre: pooled background (counts) and noise std of the score's denominator.
    grid_bg: Vec<f32>,
    grid_sigma: Vec<f32>,
    /// Per task of the score pass: scratch for one image row's background and sigma grid rows
    /// interpolated vertically to it (`2 * grid_w` values).
    row_grid: Vec<f32>,
    /// Per image row: lower grid index and weight of the upper one, in [0, 1].
    row_w: Vec<(usize, f32)>,
    /// Per image column: weight of the upper grid column, in [0, 1] (the lower one: `col_runs`).
    col_a: Vec<f32>,
    /// Runs of columns with the same lower grid index: (first column, end column, grid index).
    col_runs: Vec<(usize, usize, usize)>,
    /// Std of the denoise + sharpen response to unit white noise.
    filter_gain: f32,
    noise: UvNoiseModel,
    /// The score image (row-major, NaN where the UV image is NaN).
    score: Vec<f32>,
    /// The instruction set of the row kernels.
    simd: Simd,
}

impl UvPreprocessor {
    /// A preprocessor for `width` x `height` UV images.
    pub fn new(width: usize, height: usize, config: &UvPreprocessConfig) -> Self {
        let b = config.block_px.max(1);
        let (grid_w, grid_h) = (width.div_ceil(b).max(1), height.div_ceil(b).max(1));
        // Block centres are the interpolation knots; beyond the outer ones the value is held.
        let weights = |n: usize, g: usize| -> Vec<(usize, f32)> {
            let knot = |i: usize| ((i * b) as f32 + (((i + 1) * b).min(n) as f32) - 1.0) / 2.0;
            (0..n)
                .map(|x| {
                    if g < 2 {
                        return (0, 0.0);
                    }
                    let mut i0 = 0;
                    while i0 + 2 < g && knot(i0 + 1) <= x as f32 {
                        i0 += 1;
                    }
                    let (k0, k1) = (knot(i0), knot(i0 + 1));
                    (i0, if k1 > k0 { ((x as f32 - k0) / (k1 - k0)).clamp(0.0, 1.0) } else { 0.0 })
                })
                .collect()
        };
        let col_w = weights(width, grid_w);
        let mut col_runs: Vec<(usize, usize, usize)> = Vec::new();
        for (u, &(g, _)) in col_w.iter().enumerate() {
            match col_runs.last_mut() {
                Some(run) if run.2 == g => run.1 = u + 1,
                _ => col_runs.push((u, u + 1, g)),
            }
        }
        let r = config.denoise_radius_px;
        let box_n = (0..width).map(|u| ((u + r).min(width.saturating_sub(1)) + 1 - u.saturating_sub(r)) as f32).collect();
        let cells = grid_w * grid_h;
        let step = sample_step(b);
        let scratch_len = b.div_ceil(step) * b.div_ceil(step);
        UvPreprocessor {
            config: config.clone(),
            width,
            height,
            grid_w,
            grid_h,
            hsum: vec![0.0; width * height],
            hcnt: vec![0.0; width * height],
            band_hsum: BandScratch::new(rayon::current_num_threads(), (ROWS_PER_TASK + 2 * r).min(height) * width),
            box_n,
            den: vec![0.0; width * height],
            block_level: vec![f32::NAN; cells],
            block_var: vec![f32::NAN; cells],
            block_n: vec![0; cells],
            samples: vec![0; scratch_len * cells],
            block_k: vec![0; cells],
            scratch_len,
            columns: vec![0.0; 4 * width * grid_h],
            hmerged: vec![0; 3 * scratch_len * cells],
            hmerged_n: vec![0; cells],
            scratch: vec![0; 2 * scratch_len * grid_h],
            grid_bg: vec![f32::NAN; cells],
            grid_sigma: vec![f32::NAN; cells],
            row_grid: vec![f32::NAN; 2 * grid_w * height.div_ceil(ROWS_PER_TASK)],
            col_a: col_w.iter().map(|&(_, a)| a).collect(),
            row_w: weights(height, grid_h),
            col_runs,
            filter_gain: filter_noise_gain(config.denoise_radius_px, config.laplacian_weight),
            noise: UvNoiseModel::default(),
            score: vec![f32::NAN; width * height],
            simd: Simd::detect(),
        }
    }

    /// The large images' memory, for [`crate::huge_pages::collapse`].
    pub(crate) fn spans(&self) -> [(usize, usize); 4] {
        use crate::huge_pages::span;
        [span(&self.hsum), span(&self.hcnt), span(&self.den), span(&self.score)]
    }

    /// Runs the row kernels on `simd` where the CPU has it (same results bit for bit).
    pub fn set_simd(&mut self, simd: Simd) {
        self.simd = simd.effective();
    }

    /// The score of the last processed image (row-major, same size as the UV image).
    pub fn score(&self) -> &[f32] {
        &self.score
    }

    /// The denoised image of the last processed frame (UV counts).
    pub fn denoised(&self) -> &[f32] {
        &self.den
    }

    /// The noise model fitted to the last processed frame.
    pub fn noise_model(&self) -> UvNoiseModel {
        self.noise
    }

    /// Computes the score image of `intensity` (row-major, `width * height` UV counts).
    pub fn process(&mut self, intensity: &[f32]) {
        debug_assert_eq!(intensity.len(), self.width * self.height);
        if self.width == 0 || self.height == 0 || intensity.len() != self.width * self.height {
            self.score.fill(f32::NAN);
            return;
        }
        // Whether every pixel is finite: the row kernels then skip their per-pixel tests.
        let simd = self.simd;
        let all_finite = intensity.par_chunks(ROWS_PER_TASK * self.width).all(|c| simd::all_finite(simd, c));
        self.denoise(intensity, all_finite);
        self.block_statistics(intensity, all_finite);
        self.fit_noise();
        self.pool_blocks();
        self.score_pass();
    }

    /// Step 1: separable box filter of radius `denoise_radius_px`: the mean of the finite raw
    /// pixels of the (2r+1)^2 window clipped at the border; NaN where the pixel itself is NaN.
    /// `all_finite`: whether every pixel of `intensity` is finite.
    fn denoise(&mut self, intensity: &[f32], all_finite: bool) {
        let (w, h, r) = (self.width, self.height, self.config.denoise_radius_px);
        if r == 0 {
            self.den.copy_from_slice(intensity);
            return;
        }
        let simd = self.simd;
        let rows = ROWS_PER_TASK * w;
        if all_finite {
            // Every window is full of finite pixels: its count is the clipped window's area. Per
            // task the box sums of its rows and their halo into this thread's band (the halo rows
            // are summed again by the neighbouring task: the same sums), then the columns.
            let (bands, box_n) = (&self.band_hsum.0, &self.box_n);
            self.den.par_chunks_mut(rows).enumerate().for_each(|(t, out)| {
                let first = t * ROWS_PER_TASK;
                let (lo, hi) = (first.saturating_sub(r), (first + out.len() / w + r).min(h));
                // This thread's band: uncontended (a task waits for nothing while it holds it);
                // under a pool of more threads than bands the lock serialises a shared one.
                let slot = rayon::current_thread_index().unwrap_or(0) % bands.len().max(1);
                let Some(band) = bands.get(slot) else { return };
                let mut band = band.lock().unwrap_or_else(|e| e.into_inner());
                let Some(band) = band.get_mut(..(hi - lo) * w) else { return };
                simd::box_rows(simd, &intensity[lo * w..hi * w], band, (w, r), true);
                simd::box_columns(simd, band, box_n, (first, h, lo), r, out);
            });
            return;
        }
        self.hsum
            .par_chunks_mut(rows)
            .zip(intensity.par_chunks(rows))
            .for_each(|(dst, src)| simd::box_rows(simd, src, dst, (w, r), all_finite));
        let hsum = &self.hsum;
        self.hcnt.par_chunks_mut(rows).zip(intensity.par_chunks(rows)).for_each(|(dst, src)| {
            for (d, s) in dst.chunks_exact_mut(w).zip(src.chunks_exact(w)) {
                box_row_counts(s, d, r);
            }
        });
        let hcnt = &self.hcnt;
        self.den.par_chunks_mut(rows).enumerate().for_each(|(t, out)| {
            for (k, o) in out.chunks_exact_mut(w).enumerate() {
                let v = t * ROWS_PER_TASK + k;
                let (lo, hi) = (v.saturating_sub(r), (v + r).min(h - 1));
                let centre = &intensity[v * w..(v + 1) * w];
                for (u, a) in o.iter_mut().enumerate() {
                    let (mut s, mut n) = (hsum[lo * w + u], hcnt[lo * w + u]);
                    for vv in lo + 1..=hi {
                        s += hsum[vv * w + u];
                        n += hcnt[vv * w + u];
                    }
                    *a = if n > 0.0 && centre[u].is_finite() { s / n } else { f32::NAN };
                }
            }
        });
    }

    /// Steps 3-4 per block: samples of D for the background, mean raw level, raw pixel variance.
    fn block_statistics(&mut self, intensity: &[f32], all_finite: bool) {
        let (w, h, b, gw) = (self.width, self.height, self.config.block_px.max(1), self.grid_w);
        let step = sample_step(b);
        let (den, simd) = (&self.den, self.simd);
        (
            self.block_level.par_chunks_mut(gw),
            self.block_var.par_chunks_mut(gw),
            self.block_n.par_chunks_mut(gw),
            self.block_k.par_chunks_mut(gw),
            self.samples.par_chunks_mut(self.scratch_len * gw),
            self.columns.par_chunks_mut(4 * w),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(by, (level, var, count, kept, samples, columns))| {
                let rows = by * b..((by + 1) * b).min(h);
                // Per column over the block row (f32, vectorised across the row): sum and count
                // of the finite pixels, sum and count of the squared horizontal differences
                // (pixel u to u + 1, both finite).
                simd::column_sums(simd, &intensity[rows.start * w..rows.end * w], (w, all_finite), columns);
                let (col_sum, rest) = columns.split_at(w);
                let (col_n, rest) = rest.split_at(w);
                let (col_sq, col_pairs) = rest.split_at(w);
                for bx in 0..gw {
                    let (c0, c1) = (bx * b, ((bx + 1) * b).min(w));
                    // Level and variance of horizontal differences over the whole block (pairs
                    // may reach one pixel into the next block): f64 over the block's columns.
                    let pairs_end = c1.min(w - 1);
                    let total = |c: &[f32], end: usize| c[c0..end.max(c0)].iter().fold(0.0f64, |a, &x| a + x as f64);
                    let (sum, n_level) = (total(col_sum, c1), total(col_n, c1) as u32);
                    let (sq, n_diff) = (total(col_sq, pairs_end), total(col_pairs, pairs_end) as u32);
                    // Background: a low percentile of the denoised samples.
                    let per_block = samples.len() / gw;
                    let scratch = &mut samples[bx * per_block..(bx + 1) * per_block];
                    let mut k = 0;
                    for v in rows.clone().step_by(step) {
                        for u in (c0..c1).step_by(step) {
                            let x = den[v * w + u];
                            if x.is_finite() && k < scratch.len() {
                                scratch[k] = order_key(x);
                                k += 1;
                            }
                        }
                    }
                    simd::sort_keys(simd, &mut scratch[..k]);
                    kept[bx] = k as u32;
                    level[bx] = if n_level > 0 { (sum / n_level as f64) as f32 } else { f32::NAN };
                    var[bx] = if n_diff > 0 { (sq / n_diff as f64 / 2.0) as f32 } else { f32::NAN };
                    count[bx] = n_diff;
                }
            });
    }

    /// Step 4: least-squares fit of variance = gain * level + read_var over the blocks, repeated
    /// once without the blocks whose variance exceeds twice the first fit (edges, traces).
    fn fit_noise(&mut self) {
        let min_n = (self.config.block_px * self.config.block_px / 4).max(2) as u32;
        let mut model: Option<UvNoiseModel> = None;
        for _pass in 0..2 {
            let (mut s1, mut sx, mut sy, mut sxx, mut sxy) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
            for i in 0..self.block_var.len() {
                let (x, y) = (self.block_level[i] as f64, self.block_var[i] as f64);
                if self.block_n[i] < min_n || !x.is_finite() || !y.is_finite() {
                    continue;
                }
                if let Some(m) = model {
                    if y > NOISE_FIT_OUTLIER_RATIO * m.sigma(x as f32).powi(2) as f64 {
                        continue;
                    }
                }
                s1 += 1.0;
                sx += x;
                sy += y;
                sxx += x * x;
                sxy += x * y;
            }
            if s1 < 1.0 {
                break;
            }
            let (mx, my) = (sx / s1, sy / s1);
            let vxx = sxx / s1 - mx * mx;
            let mut gain = if vxx > 1e-6 { (sxy / s1 - mx * my) / vxx } else { 0.0 };
            let mut read = my - gain * mx;
            if gain < 0.0 || read < 0.0 {
                // The levels are too alike to separate shot from read noise: one constant.
                gain = if read < 0.0 { my / mx.max(1e-6) } else { 0.0 };
                read = if read < 0.0 { 0.0 } else { my };
            }
            model = Some(UvNoiseModel { gain: gain as f32, read_var: read as f32 });
        }
        let floor = self.config.min_std * self.config.min_std;
        self.noise = model.unwrap_or(UvNoiseModel { gain: 0.0, read_var: floor });
    }

    /// Pools the blocks into grid values: background = the low percentile of the samples of the
    /// 3x3 blocks around (a trace covering less than the rest of that window does not raise it);
    /// sigma of the score's denominator per the normalisation mode.
    fn pool_blocks(&mut self) {
        let (gw, gh, len) = (self.grid_w, self.grid_h, self.scratch_len);
        let pct = self.config.background_percentile.clamp(0.0, 1.0);
        let (gain, min_std, mode, noise) = (self.filter_gain, self.config.min_std, self.config.normalisation, self.noise);
        // The percentile of the 3x3 blocks is exact: the blocks' sorted samples are merged per
        // row of three, and the rank is walked over the three rows' merges.
        let (samples, kept, simd) = (&self.samples, &self.block_k, self.simd);
        (self.hmerged.par_chunks_mut(3 * len * gw), self.hmerged_n.par_chunks_mut(gw), self.scratch.par_chunks_mut(2 * len))
            .into_par_iter()
            .enumerate()
            .for_each(|(gy, (out, out_n, tmp))| {
                let block = |x: usize| {
                    let i = gy * gw + x;
                    &samples[i * len..i * len + kept[i] as usize]
                };
                for gx in 0..gw {
                    let (lo, hi) = (gx.saturating_sub(1), (gx + 1).min(gw - 1));
                    let dst = &mut out[gx * 3 * len..(gx + 1) * 3 * len];
                    let third: &[i32] = if hi > lo + 1 { block(hi) } else { &[] };
                    let n = if hi == lo {
                        let b = block(lo);
                        dst[..b.len()].copy_from_slice(b);
                        b.len()
                    } else if let Some(n) = simd::merge3_keys(simd, [block(lo), block(lo + 1), third], dst) {
                        n
                    } else {
                        let m = merge_sorted(block(lo), block(lo + 1), tmp);
                        if hi > lo + 1 {
                            merge_sorted(&tmp[..m], block(hi), dst)
                        } else {
                            dst[..m].copy_from_slice(&tmp[..m]);
                            m
                        }
                    };
                    out_n[gx] = n as u32;
                }
            });
        let (hmerged, hmerged_n, block_var) = (&self.hmerged, &self.hmerged_n, &self.block_var);
        (self.grid_bg.par_chunks_mut(gw), self.grid_sigma.par_chunks_mut(gw)).into_par_iter().enumerate().for_each(
            |(gy, (bg_row, sigma_row))| {
                for gx in 0..gw {
                    let (mut vars, mut nv) = ([0.0f32; 9], 0usize);
                    let mut lists: [&[i32]; 3] = [&[], &[], &[]];
                    for (j, y) in (gy.saturating_sub(1)..(gy + 2).min(gh)).enumerate() {
                        let i = y * gw + gx;
                        lists[j] = &hmerged[i * 3 * len..i * 3 * len + hmerged_n[i] as usize];
                        for x in gx.saturating_sub(1)..(gx + 2).min(gw) {
                            let v = block_var[y * gw + x];
                            if v.is_finite() {
                                vars[nv] = v;
                                nv += 1;
                            }
                        }
                    }
                    let k: usize = lists.iter().map(|l| l.len()).sum();
                    let bg = if k == 0 {
                        f32::NAN
                    } else {
                        let idx = (((k - 1) as f32 * pct).round() as usize).min(k - 1);
                        from_order_key(kth_of_sorted(&lists, idx))
                    };
                    bg_row[gx] = bg;
                    let sigma = match mode {
                        UvNormalisation::LocalContrast if nv > 0 => vars[..nv].select_nth_unstable_by(nv / 2, f32::total_cmp).1.sqrt(),
                        _ => noise.sigma(bg),
                    };
                    sigma_row[gx] = sigma.max(min_std) * gain;
                }
            },
        );
    }

    /// Steps 2 and 5: Laplacian sharpening of D and the normalised score.
    fn score_pass(&mut self) {
        let (w, gw, gh) = (self.width, self.grid_w, self.grid_h);
        let lw = self.config.laplacian_weight;
        let min_std = self.config.min_std;
        let mode = self.config.normalisation;
        let job = ScoreRows {
            first_row: 0,
            den: &self.den,
            width: w,
            grid_w: gw,
            laplacian_weight: lw,
            min_std,
            mode,
            col_a: &self.col_a,
            col_runs: &self.col_runs,
            grid: (&self.grid_bg, &self.grid_sigma, gh),
            row_w: &self.row_w,
        };
        let simd = self.simd;
        (self.score.par_chunks_mut(ROWS_PER_TASK * w), self.row_grid.par_chunks_mut(2 * gw))
            .into_par_iter()
            .enumerate()
            .for_each(|(t, (out, row_grid))| simd::score_rows(simd, ScoreRows { first_row: t * ROWS_PER_TASK, ..job }, out, row_grid));
    }
}

/// What [`score_rows`] reads: the denoised image and the background and sigma grids
/// interpolated to each image row.
#[derive(Clone, Copy)]
pub(super) struct ScoreRows<'a> {
    /// The image row of the first output row.
    first_row: usize,
    den: &'a [f32],
    width: usize,
    grid_w: usize,
    laplacian_weight: f32,
    min_std: f32,
    mode: UvNormalisation,
    /// Per column: the weight of the upper grid knot.
    col_a: &'a [f32],
    col_runs: &'a [(usize, usize, usize)],
    /// The background and sigma grids (`grid_w` x grid height, the third value) at the block
    /// centres.
    grid: (&'a [f32], &'a [f32], usize),
    /// Per image row: the lower grid row and the weight of the upper one.
    row_w: &'a [(usize, f32)],
}

/// Steps 2 and 5 for the rows of `out` (image rows from `job.first_row`): sharpen, then
/// normalise against the background and sigma grids interpolated bilinearly (vertically per row
/// into `row_grid`, `2 * grid_w` values of scratch, then horizontally between the row's knots).
#[inline(always)]
pub(super) fn score_rows(job: ScoreRows<'_>, out: &mut [f32], row_grid: &mut [f32]) {
    let ScoreRows { first_row, den, width: w, grid_w: gw, laplacian_weight: lw, min_std, mode, col_a, col_runs, grid, row_w } = job;
    let (grid_bg, grid_sigma, gh) = grid;
    let (rb, rs) = row_grid[..2 * gw].split_at_mut(gw);
    let h = den.len() / w;
    for (k, out) in out.chunks_exact_mut(w).enumerate() {
        let v = first_row + k;
        let (up, down) = (v.saturating_sub(1), (v + 1).min(h - 1));
        let row = &den[v * w..(v + 1) * w];
        let (row_up, row_down) = (&den[up * w..(up + 1) * w], &den[down * w..(down + 1) * w]);
        // S = D - w * laplacian(D) (4-neighbour, edges replicated).
        sharpen_row(row, row_up, row_down, lw, out);
        if mode == UvNormalisation::None {
            continue;
        }
        // The grid rows around row v, interpolated vertically to it.
        let (g0, b) = row_w[v];
        let g1 = (g0 + 1).min(gh - 1);
        for (o, g) in [(&mut *rb, grid_bg), (&mut *rs, grid_sigma)] {
            let (top, bottom) = (&g[g0 * gw..(g0 + 1) * gw], &g[g1 * gw..(g1 + 1) * gw]);
            for ((o, &top), &bottom) in o.iter_mut().zip(top).zip(bottom) {
                *o = top + b * (bottom - top);
            }
        }
        let (rb, rs) = (&*rb, &*rs);
        for &(u0, u1, f0) in col_runs {
            let f1 = (f0 + 1).min(gw - 1);
            let (b0, db, s0, ds) = (rb[f0], rb[f1] - rb[f0], rs[f0], rs[f1] - rs[f0]);
            let (seg, weights) = (&mut out[u0..u1], &col_a[u0..u1]);
            match mode {
                UvNormalisation::FlatField => {
                    for (o, &a) in seg.iter_mut().zip(weights) {
                        *o = *o / (b0 + a * db).max(min_std) - 1.0;
                    }
                }
                _ => {
                    for (o, &a) in seg.iter_mut().zip(weights) {
                        *o = (*o - (b0 + a * db)) / (s0 + a * ds);
                    }
                }
            }
        }
    }
}

/// Whether every value of `x` is finite (branch-free, so that it vectorises).
#[inline(always)]
pub(super) fn all_finite(x: &[f32]) -> bool {
    x.iter().fold(true, |a, v| a & v.is_finite())
}

/// The horizontal box sums ([`box_row_sums`], radius `r`) of the `width`-wide rows of `src`
/// into `dst`; `all_finite`: every value of `src` is finite, so the per-value test is skipped.
#[inline(always)]
pub(super) fn box_rows(src: &[f32], dst: &mut [f32], (width, r): (usize, usize), all_finite: bool) {
    for (d, s) in dst.chunks_exact_mut(width).zip(src.chunks_exact(width)) {
        if all_finite {
            box_row_sums::<false>(s, d, r);
        } else {
            box_row_sums::<true>(s, d, r);
        }
    }
}

/// The denoised rows of an image without NaN: per row of `out` (from image row `first`, of
/// `height`), the vertical sum of the horizontal box sums `hsum` (from image row `base`, at
/// most `first - r`) over the clipped window of radius `r`, divided by the window's area
/// (`box_n`: per column, the horizontal extent).
#[inline(always)]
pub(super) fn box_columns(hsum: &[f32], box_n: &[f32], (first, height, base): (usize, usize, usize), r: usize, out: &mut [f32]) {
    let w = box_n.len();
    for (k, o) in out.chunks_exact_mut(w).enumerate() {
        let v = first + k;
        let (lo, hi) = (v.saturating_sub(r), (v + r).min(height - 1));
        // Rows of `hsum` from here.
        let Some((lo, hi)) = lo.checked_sub(base).zip(hi.checked_sub(base)) else { continue };
        // A whole window of radius 1-3 (the default is 2): one pass, its rows unrolled.
        if hi + 1 - lo == 2 * r + 1 && (hi + 1) * w <= hsum.len() {
            let rows = &hsum[lo * w..(hi + 1) * w];
            match r {
                1 => box_column_window::<1>(rows, box_n, o),
                2 => box_column_window::<2>(rows, box_n, o),
                3 => box_column_window::<3>(rows, box_n, o),
                _ => box_column_passes(rows, box_n, o),
            }
            continue;
        }
        o.copy_from_slice(&hsum[lo * w..(lo + 1) * w]);
        for vv in lo + 1..=hi {
            for (a, &x) in o.iter_mut().zip(&hsum[vv * w..(vv + 1) * w]) {
                *a += x;
            }
        }
        let nv = (hi + 1 - lo) as f32;
        for (a, &nh) in o.iter_mut().zip(box_n) {
            *a /= nh * nv;
        }
    }
}

/// One row of [`box_columns`] whose window is the `2R + 1` rows of `rows` (each `box_n.len()`
/// wide): their sum in row order, divided by the window's area, in one pass.
#[inline(always)]
fn box_column_window<const R: usize>(rows: &[f32], box_n: &[f32], out: &mut [f32]) {
    let w = box_n.len().min(out.len());
    if rows.len() < (2 * R + 1) * w {
        return;
    }
    let row: [&[f32]; 7] = std::array::from_fn(|j| if j <= 2 * R { &rows[j * w..(j + 1) * w] } else { &rows[..w] });
    let nv = (2 * R + 1) as f32;
    for (u, (o, &nh)) in out[..w].iter_mut().zip(&box_n[..w]).enumerate() {
        let mut s = row[0][u];
        for r in &row[1..=2 * R] {
            s += r[u];
        }
        *o = s / (nh * nv);
    }
}

/// [`box_column_window`] for any radius: the rows added one pass each.
#[inline(always)]
fn box_column_passes(rows: &[f32], box_n: &[f32], out: &mut [f32]) {
    let w = box_n.len();
    let n = rows.len() / w.max(1);
    out.copy_from_slice(&rows[..w]);
    for vv in 1..n {
        for (a, &x) in out.iter_mut().zip(&rows[vv * w..(vv + 1) * w]) {
            *a += x;
        }
    }
    let nv = n as f32;
    for (a, &nh) in out.iter_mut().zip(box_n) {
        *a /= nh * nv;
    }
}

/// Column accumulators over the `width`-wide rows of `block_rows` into `columns` (four planes
/// of `width`): sum and count of the finite pixels, sum and count of the squared horizontal
/// differences (pixel u to u + 1, both finite). f32, vectorised across the row. `all_finite`:
/// every value of `block_rows` is finite, so the per-value tests are skipped.
#[inline(always)]
pub(super) fn column_sums(block_rows: &[f32], (width, all_finite): (usize, bool), columns: &mut [f32]) {
    if all_finite {
        column_sums_of::<false>(block_rows, width, columns);
    } else {
        column_sums_of::<true>(block_rows, width, columns);
    }
}

/// [`column_sums`]; `MASK`: whether the rows may hold values that are not finite (else the
/// tests are skipped: the same sums and counts).
#[inline(always)]
fn column_sums_of<const MASK: bool>(block_rows: &[f32], width: usize, columns: &mut [f32]) {
    let w = width;
    let (col_sum, rest) = columns.split_at_mut(w);
    let (col_n, rest) = rest.split_at_mut(w);
    let (col_sq, col_pairs) = rest.split_at_mut(w);
    for c in [&mut *col_sum, &mut *col_n, &mut *col_sq, &mut *col_pairs] {
        c.fill(0.0);
    }
    for row in block_rows.chunks_exact(w) {
        for ((s, n), &x) in col_sum.iter_mut().zip(col_n.iter_mut()).zip(row) {
            let ok = !MASK || x.is_finite();
            *s += if ok { x } else { 0.0 };
            *n += if ok { 1.0 } else { 0.0 };
        }
        let pairs = col_sq.iter_mut().zip(col_pairs.iter_mut()).zip(row.iter().zip(&row[1..]));
        for ((q, n), (&x, &y)) in pairs {
            let ok = !MASK || (x.is_finite() & y.is_finite());
            let d = if ok { y - x } else { 0.0 };
            *q += d * d;
            *n += if ok { 1.0 } else { 0.0 };
        }
    }
}

/// An integer whose order is [`f32::total_cmp`]'s order of the floats (the same transform).
#[inline]
fn order_key(x: f32) -> i32 {
    let b = x.to_bits() as i32;
    b ^ (((b >> 31) as u32) >> 1) as i32
}

/// The float of an [`order_key`] (the transform is its own inverse).
#[inline]
fn from_order_key(k: i32) -> f32 {
    f32::from_bits((k ^ (((k >> 31) as u32) >> 1) as i32) as u32)
}

/// Merges two sorted lists into `out`; returns the number written.
fn merge_sorted(a: &[i32], b: &[i32], out: &mut [i32]) -> usize {
    let (mut i, mut j) = (0, 0);
    let n = (a.len() + b.len()).min(out.len());
    for o in out[..n].iter_mut() {
        let take_b = i >= a.len() || (j < b.len() && b[j] < a[i]);
        if take_b {
            *o = b[j];
            j += 1;
        } else {
            *o = a[i];
            i += 1;
        }
    }
    n
}

/// The `idx`-th smallest (0-based) of the union of three sorted lists of keys below
/// `i32::MAX`; `idx` must be below their total length.
fn kth_of_sorted(lists: &[&[i32]; 3], idx: usize) -> i32 {
    let mut pos = [0usize; 3];
    let head = |pos: &[usize; 3], j: usize| lists[j].get(pos[j]).copied().unwrap_or(i32::MAX);
    // While at least three elements are to be skipped, skip t = idx / 3 at once from the list
    // whose t-th remaining key is the smallest (the first such list on ties): each of those t
    // keys has at most 3 (t - 1) < idx keys before it (a list with fewer than t left counts as
    // i32::MAX), so none is the answer. Then walk the last few steps one key at a time.
    let mut idx = idx;
    while idx >= 3 {
        let t = idx / 3;
        let at = |j: usize| lists[j].get(pos[j] + t - 1).copied().unwrap_or(i32::MAX);
        let (a0, a1, a2) = (at(0), at(1), at(2));
        let best = if a1 < a0 {
            if a2 < a1 {
                2
            } else {
                1
            }
        } else if a2 < a0 {
            2
        } else {
            0
        };
        pos[best] += t;
        idx -= t;
    }
    for _ in 0..idx {
        let (h0, h1, h2) = (head(&pos, 0), head(&pos, 1), head(&pos, 2));
        let best = if h1 < h0 {
            if h2 < h1 {
                2
            } else {
                1
            }
        } else if h2 < h0 {
            2
        } else {
            0
        };
        pos[best] += 1;
    }
    head(&pos, 0).min(head(&pos, 1)).min(head(&pos, 2))
}

/// Pixel step of the background samples in a block: at most 8x8 samples per block (64).
fn sample_step(block_px: usize) -> usize {
    block_px.div_ceil(8).max(1)
}

/// `S = D - w * laplacian(D)` of one row of D (4-neighbour Laplacian, edges replicated).
#[inline(always)]
fn sharpen_row(row: &[f32], up: &[f32], down: &[f32], lw: f32, out: &mut [f32]) {
    let w = row.len();
    let at = |u: usize, left: usize, right: usize| {
        let c = row[u];
        c - lw * (row[left] + row[right] + up[u] + down[u] - 4.0 * c)
    };
    if w < 3 {
        for (u, o) in out.iter_mut().enumerate() {
            *o = at(u, u.saturating_sub(1), (u + 1).min(w - 1));
        }
        return;
    }
    out[0] = at(0, 0, 1);
    out[w - 1] = at(w - 1, w - 2, w - 1);
    let inner =
        out[1..w - 1].iter_mut().zip(&row[1..w - 1]).zip(row[..w - 2].iter().zip(&row[2..])).zip(up[1..w - 1].iter().zip(&down[1..w - 1]));
    for (((o, &c), (&l, &r)), (&a, &b)) in inner {
        *o = c - lw * (l + r + a + b - 4.0 * c);
    }
}

/// Per pixel of one row, the sum of the finite values of its horizontal window of radius `r`
/// (clipped at the border), added in the order `x[u]`, then `x[u - d]` and `x[u + d]` for
/// d = 1..=r. Radii 1 to 3 (the default is 2) take one pass over the row's interior with the
/// window unrolled ([`box_row_interior`]); the others, `2r + 1` passes ([`add_shifted`]).
/// `MASK`: whether the row may hold values that are not finite (else the test is skipped: the
/// same sums).
#[inline(always)]
fn box_row_sums<const MASK: bool>(src: &[f32], dst: &mut [f32], r: usize) {
    let finite = |x: f32| if !MASK || x.is_finite() { x } else { 0.0 };
    let w = src.len().min(dst.len());
    let (src, dst) = (&src[..w], &mut dst[..w]);
    if (1..=3).contains(&r) && w > 2 * r {
        match r {
            1 => box_row_interior::<1, MASK>(src, dst),
            2 => box_row_interior::<2, MASK>(src, dst),
            _ => box_row_interior::<3, MASK>(src, dst),
        }
        // The border pixels, their windows clipped, in the same order.
        for u in (0..r).chain(w - r..w) {
            let mut s = finite(src[u]);
            for d in 1..=r {
                if u >= d {
                    s += finite(src[u - d]);
                }
                if u + d < w {
                    s += finite(src[u + d]);
                }
            }
            dst[u] = s;
        }
        return;
    }
    for (d, &x) in dst.iter_mut().zip(src) {
        *d = finite(x);
    }
    add_shifted(src, dst, r, w, finite);
}

/// [`box_row_sums`] of radius `R` at the pixels `R..w - R` of a row (`w > 2R`), whose windows
/// are whole: one pass, the window's `2R + 1` reads unrolled.
#[inline(always)]
fn box_row_interior<const R: usize, const MASK: bool>(src: &[f32], dst: &mut [f32]) {
    let finite = |x: f32| if !MASK || x.is_finite() { x } else { 0.0 };
    let w = src.len().min(dst.len());
    let n = w - 2 * R;
    // windows[j][k] = src[k + j]: the window of pixel R + k is windows[0..=2R][k].
    let windows: [&[f32]; 7] = std::array::from_fn(|j| if j <= 2 * R { &src[j..j + n] } else { &src[..n] });
    for (k, o) in dst[R..R + n].iter_mut().enumerate() {
        let mut s = finite(windows[R][k]);
        for d in 1..=R {
            s += finite(windows[R - d][k]);
            s += finite(windows[R + d][k]);
        }
        *o = s;
    }
}

/// Per pixel of one row, the number of finite values of its horizontal window of radius `r`.
fn box_row_counts(src: &[f32], dst: &mut [f32], r: usize) {
    let w = src.len();
    for (d, &x) in dst.iter_mut().zip(src) {
        *d = x.is_finite() as u32 as f32;
    }
    add_shifted(src, dst, r, w, |x| x.is_finite() as u32 as f32);
}

/// Adds `f(src[u - d])` and `f(src[u + d])` to `dst[u]` for d = 1..=r where inside the row,
/// offsets in increasing order (a fixed summation order).
#[inline(always)]
fn add_shifted(src: &[f32], dst: &mut [f32], r: usize, w: usize, f: impl Fn(f32) -> f32) {
    for d in 1..=r.min(w.saturating_sub(1)) {
        for (o, &x) in dst[d..].iter_mut().zip(&src[..w - d]) {
            *o += f(x);
        }
        for (o, &x) in dst[..w - d].iter_mut().zip(&src[d..]) {
            *o += f(x);
        }
    }
}

/// Std of `B - w * laplacian(B)` applied to unit white noise, B the box of radius `r`: the
/// L2 norm of the combined kernel.
fn filter_noise_gain(r: usize, w: f32) -> f32 {
    let side = 2 * r + 3;
    let box_at = |x: isize, y: isize| -> f32 {
        let (r, n) = (r as isize, (2 * r + 1) as f32);
        if x.abs() <= r && y.abs() <= r {
            1.0 / (n * n)
        } else {
            0.0
        }
    };
    let mut sq = 0.0f32;
    let half = (side / 2) as isize;
    for y in -half..=half {
        for x in -half..=half {
            let lap = box_at(x - 1, y) + box_at(x + 1, y) + box_at(x, y - 1) + box_at(x, y + 1) - 4.0 * box_at(x, y);
            let k = box_at(x, y) - w * lap;
            sq += k * k;
        }
    }
    sq.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_columns_match_the_row_passes_bit_for_bit() {
        let (w, h) = (9usize, 11usize);
        let hsum: Vec<f32> = (0..w * h).map(|i| ((i * 53) % 17) as f32 * 0.7 + 1e-3 * i as f32).collect();
        let box_n: Vec<f32> = (0..w).map(|u| (3 + u % 3) as f32).collect();
        for r in 0..=4 {
            // The reference: the window's rows added one pass each, then the division.
            let mut want = vec![0.0f32; w * h];
            for (v, o) in want.chunks_exact_mut(w).enumerate() {
                let (lo, hi) = (v.saturating_sub(r), (v + r).min(h - 1));
                o.copy_from_slice(&hsum[lo * w..(lo + 1) * w]);
                for vv in lo + 1..=hi {
                    for (a, &x) in o.iter_mut().zip(&hsum[vv * w..(vv + 1) * w]) {
                        *a += x;
                    }
                }
                for (a, &nh) in o.iter_mut().zip(&box_n) {
                    *a /= nh * (hi + 1 - lo) as f32;
                }
            }
            let mut got = vec![0.0f32; w * h];
            box_columns(&hsum, &box_n, (0, h, 0), r, &mut got);
            assert_eq!(got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), want.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), "r={r}");
        }
    }

    #[test]
    fn box_row_sums_match_the_shifted_passes_bit_for_bit() {
        // The 2r + 1 passes of add_shifted are the reference order of the additions.
        let reference = |src: &[f32], r: usize| {
            let finite = |x: f32| if x.is_finite() { x } else { 0.0 };
            let mut dst: Vec<f32> = src.iter().map(|&x| finite(x)).collect();
            add_shifted(src, &mut dst, r, src.len(), finite);
            dst
        };
        for w in [1usize, 2, 5, 7, 8, 13, 64] {
            let clean: Vec<f32> = (0..w).map(|u| ((u * 37) % 11) as f32 * 0.3 + 1e-3 * u as f32).collect();
            let mut holed = clean.clone();
            for u in (0..w).step_by(5) {
                holed[u] = if u % 2 == 0 { f32::NAN } else { f32::INFINITY };
            }
            for r in 0..=4 {
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let mut out = vec![0.0; w];
                box_row_sums::<true>(&holed, &mut out, r);
                assert_eq!(bits(&out), bits(&reference(&holed, r)), "w={w} r={r} with NaN");
                box_row_sums::<false>(&clean, &mut out, r);
                assert_eq!(bits(&out), bits(&reference(&clean, r)), "w={w} r={r} finite");
            }
        }
    }

    fn image(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    /// A deterministic standard normal sample from a pixel index (Box-Muller on a hash).
    fn normal(i: usize) -> f32 {
        let hash = |x: u64| {
            let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (a, b) = (hash(2 * i as u64).max(1e-12), hash(2 * i as u64 + 1));
        ((-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()) as f32
    }

    #[test]
    fn a_stain_on_an_unevenly_lit_background_stands_out() {
        // UV lighting doubling left to right (5 to 10 counts), shot + read noise, and a 16x16 px
        // stain of +8 counts.
        let (w, h) = (192, 96);
        let stain = |u: usize, v: usize| (120..136).contains(&u) && (40..56).contains(&v);
        let img = image(w, h, |u, v| {
            let level = 5.0 + 5.0 * u as f32 / w as f32 + if stain(u, v) { 8.0 } else { 0.0 };
            (level + (0.6 * level + 2.25f32).sqrt() * normal(7 + v * w + u)).round().max(0.0)
        });
        let mut p = UvPreprocessor::new(w, h, &UvPreprocessConfig::default());
        p.process(&img);
        let s = p.score();
        let centre = (44..52).flat_map(|v| (124..132).map(move |u| (u, v))).filter(|&(u, v)| s[v * w + u] > 4.0).count();
        let far = |u: usize, v: usize| !((110..146).contains(&u) && (30..66).contains(&v));
        let (mut n_out, mut false_pos) = (0, 0);
        for v in 0..h {
            for u in 0..w {
                if far(u, v) {
                    n_out += 1;
                    false_pos += (s[v * w + u] > 4.0) as usize;
                }
            }
        }
        assert_eq!(centre, 64, "stain centre pixels above z = 4");
        assert!((false_pos as f32) < 0.002 * n_out as f32, "{false_pos} of {n_out} background pixels above z = 4");
        // The same image processed twice gives the same score (no state leaks between frames).
        let before = s.to_vec();
        p.process(&img);
        assert_eq!(before, p.score());
    }

    #[test]
    fn shot_noise_is_fitted_and_a_weak_stain_scores_high_while_noise_does_not() {
        // Shot + read noise like the simulator's UV camera: variance = 0.6 * level + 1.5^2, on a
        // background of 3.5 counts with a 30x30 px stain of 10 counts.
        let (w, h) = (160, 128);
        let stain = |u: usize, v: usize| (60..90).contains(&u) && (40..70).contains(&v);
        let img = image(w, h, |u, v| {
            let level = if stain(u, v) { 10.0 } else { 3.5 + 0.5 * v as f32 / h as f32 };
            let sigma = (0.6 * level + 2.25f32).sqrt();
            (level + sigma * normal(v * w + u)).round().max(0.0)
        });
        let mut p = UvPreprocessor::new(w, h, &UvPreprocessConfig::default());
        p.process(&img);
        let m = p.noise_model();
        let sigma_bg = m.sigma(3.7);
        assert!((sigma_bg - (0.6f32 * 3.7 + 2.25).sqrt()).abs() < 0.35, "{m:?}: sigma at 3.7 counts {sigma_bg}");
        let s = p.score();
        let inner = |u: usize, v: usize| (63..87).contains(&u) && (43..67).contains(&v);
        let far = |u: usize, v: usize| !((52..98).contains(&u) && (32..78).contains(&v));
        let (mut hit, mut n_in, mut false_pos, mut n_out) = (0, 0, 0, 0);
        for v in 0..h {
            for u in 0..w {
                if inner(u, v) {
                    n_in += 1;
                    hit += (s[v * w + u] > 4.0) as usize;
                } else if far(u, v) {
                    n_out += 1;
                    false_pos += (s[v * w + u] > 4.0) as usize;
                }
            }
        }
        assert!(hit as f32 > 0.98 * n_in as f32, "{hit} of {n_in} stain pixels above z = 4");
        assert!((false_pos as f32) < 0.002 * n_out as f32, "{false_pos} of {n_out} clean pixels above z = 4");
    }

    #[test]
    fn denoise_is_the_mean_of_the_finite_pixels_of_the_clipped_window() {
        let (w, h) = (23, 17);
        let img = image(w, h, |u, v| ((u * 7 + v * 13) % 11) as f32 + 0.25 * normal(v * w + u));
        let mut holed = img.clone();
        holed[5 * w + 4] = f32::NAN;
        holed[16 * w + 22] = f32::INFINITY;
        let cfg = UvPreprocessConfig::default();
        let r = cfg.denoise_radius_px as isize;
        let mut p = UvPreprocessor::new(w, h, &cfg);
        for data in [&img, &holed] {
            p.process(data);
            for v in 0..h as isize {
                for u in 0..w as isize {
                    let (mut s, mut n) = (0.0f64, 0);
                    for vv in (v - r).max(0)..=(v + r).min(h as isize - 1) {
                        for uu in (u - r).max(0)..=(u + r).min(w as isize - 1) {
                            let x = data[(vv * w as isize + uu) as usize];
                            if x.is_finite() {
                                s += x as f64;
                                n += 1;
                            }
                        }
                    }
                    let got = p.denoised()[(v * w as isize + u) as usize];
                    if data[(v * w as isize + u) as usize].is_finite() {
                        assert!((got as f64 - s / n as f64).abs() < 1e-4, "({u}, {v}): {got} vs {}", s / n as f64);
                    } else {
                        assert!(got.is_nan());
                    }
                }
            }
        }
        // Away from the holes, the image with NaN pixels (general path) denoises bit for bit
        // like the finite one (fast path).
        p.process(&img);
        let clean = p.denoised().to_vec();
        p.process(&holed);
        for v in 10..h - 3 {
            for u in 0..w - 3 {
                assert_eq!(clean[v * w + u].to_bits(), p.denoised()[v * w + u].to_bits(), "({u}, {v})");
            }
        }
    }

    #[test]
    fn flat_field_is_relative_brightness() {
        let (w, h) = (32, 32);
        let img = image(w, h, |_, _| 50.0);
        let cfg = UvPreprocessConfig { normalisation: UvNormalisation::FlatField, ..Default::default() };
        let mut p = UvPreprocessor::new(w, h, &cfg);
        p.process(&img);
        assert!(p.score().iter().all(|x| x.abs() < 1e-5));
    }

    #[test]
    fn the_rank_of_merged_sorted_lists_is_the_selected_one() {
        let mut all: Vec<f32> = (0..150).map(|i| ((i * 53) % 97) as f32 * 0.5 - 3.0).collect();
        all.extend([-0.0, 0.0, f32::MAX, -f32::MAX, f32::MIN_POSITIVE, -1e-40]);
        for &x in &all {
            assert_eq!(from_order_key(order_key(x)).to_bits(), x.to_bits());
        }
        let keys: Vec<i32> = all.iter().map(|&x| order_key(x)).collect();
        let (mut a, mut b, mut c) = (keys[..40].to_vec(), keys[40..41].to_vec(), keys[41..].to_vec());
        for l in [&mut a, &mut b, &mut c] {
            l.sort_unstable();
        }
        let mut ab = vec![0; 41];
        assert_eq!(merge_sorted(&a, &b, &mut ab), 41);
        for idx in 0..all.len() {
            let want = *all.clone().select_nth_unstable_by(idx, f32::total_cmp).1;
            assert_eq!(from_order_key(kth_of_sorted(&[&ab, &[], &c], idx)).to_bits(), want.to_bits(), "{idx}");
            assert_eq!(from_order_key(kth_of_sorted(&[&c, &a, &b], idx)).to_bits(), want.to_bits(), "{idx}");
        }
        // Many ties across lists of uneven lengths (the skipping steps meet equal keys).
        let tied: Vec<i32> = (0..300).map(|i| ((i * 7) % 5) as i32).collect();
        let (mut p, mut q, mut r) = (tied[..17].to_vec(), tied[17..200].to_vec(), tied[200..].to_vec());
        for l in [&mut p, &mut q, &mut r] {
            l.sort_unstable();
        }
        let mut sorted = tied.clone();
        sorted.sort_unstable();
        for (idx, &want) in sorted.iter().enumerate() {
            assert_eq!(kth_of_sorted(&[&p, &q, &r], idx), want, "{idx}");
            assert_eq!(kth_of_sorted(&[&r, &p, &q], idx), want, "{idx}");
        }
    }

    #[test]
    fn the_filter_gain_is_the_kernel_norm() {
        assert!((filter_noise_gain(0, 0.0) - 1.0).abs() < 1e-6);
        assert!((filter_noise_gain(2, 0.0) - 0.2).abs() < 1e-6);
        assert!((filter_noise_gain(0, 1.0) - (25.0f32 + 4.0).sqrt()).abs() < 1e-5);
    }
}

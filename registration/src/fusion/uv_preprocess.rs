//! UV preprocessing, at the UV camera's resolution: the paper's Laplacian high-pass to sharpen,
//! then a flat-field or local-contrast normalisation, because indoor UV is weak and uneven.
//!
//! Local statistics are gathered on blocks of `block_px` pixels, pooled over 3x3 blocks, and
//! interpolated bilinearly between block centres: O(pixels), no per-frame allocation.

use rayon::prelude::*;

use super::config::{UvNormalisation, UvPreprocessConfig};

/// Sharpens and normalises UV images of one size into a score image (reusing its buffers).
#[derive(Debug, Clone)]
pub struct UvPreprocessor {
    config: UvPreprocessConfig,
    width: usize,
    height: usize,
    grid_w: usize,
    grid_h: usize,
    /// Per block: sum, sum of squares, count of finite pixels.
    block_sum: Vec<f64>,
    block_sq: Vec<f64>,
    block_n: Vec<u32>,
    /// Per block centre: pooled local mean and std (UV counts).
    grid_mean: Vec<f32>,
    grid_std: Vec<f32>,
    /// Per image column / row: lower grid index and weight of the upper one (outside [0, 1]
    /// beyond the outer block centres, where the statistics are extrapolated).
    col_w: Vec<(usize, f32)>,
    row_w: Vec<(usize, f32)>,
    /// The score image (row-major, NaN where the UV image is NaN).
    score: Vec<f32>,
}

impl UvPreprocessor {
    /// A preprocessor for `width` x `height` UV images.
    pub fn new(width: usize, height: usize, config: &UvPreprocessConfig) -> Self {
        let b = config.block_px.max(1);
        let (grid_w, grid_h) = (width.div_ceil(b).max(1), height.div_ceil(b).max(1));
        // The pooled statistics of grid cell g describe the 3x3-block window around it, whose
        // centre (a knot) is off the block centre at the borders: interpolate between knots,
        // extrapolating linearly beyond the outer ones.
        let weights = |n: usize, g: usize| -> Vec<(usize, f32)> {
            let knot = |i: usize| ((i.saturating_sub(1) * b) as f32 + (((i + 2) * b).min(n) as f32) - 1.0) / 2.0;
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
                    (i0, if k1 > k0 { (x as f32 - k0) / (k1 - k0) } else { 0.0 })
                })
                .collect()
        };
        let cells = grid_w * grid_h;
        UvPreprocessor {
            config: config.clone(),
            width,
            height,
            grid_w,
            grid_h,
            block_sum: vec![0.0; cells],
            block_sq: vec![0.0; cells],
            block_n: vec![0; cells],
            grid_mean: vec![0.0; cells],
            grid_std: vec![0.0; cells],
            col_w: weights(width, grid_w),
            row_w: weights(height, grid_h),
            score: vec![f32::NAN; width * height],
        }
    }

    /// The score of the last processed image (row-major, same size as the UV image).
    pub fn score(&self) -> &[f32] {
        &self.score
    }

    /// Computes the score image of `intensity` (row-major, `width * height` UV counts).
    pub fn process(&mut self, intensity: &[f32]) {
        debug_assert_eq!(intensity.len(), self.width * self.height);
        self.block_statistics(intensity);
        self.pool_blocks();
        let (w, h) = (self.width, self.height);
        let lw = self.config.laplacian_weight;
        let min_std = self.config.min_std;
        let mode = self.config.normalisation;
        let (gw, col_w, row_w) = (self.grid_w, &self.col_w, &self.row_w);
        let (gm, gs) = (&self.grid_mean, &self.grid_std);
        self.score.par_chunks_mut(w).enumerate().for_each(|(v, out)| {
            let (g0, b) = row_w[v];
            let g1 = (g0 + 1).min(self.grid_h - 1);
            let (up, down) = (v.saturating_sub(1), (v + 1).min(h - 1));
            let row = &intensity[v * w..(v + 1) * w];
            let (row_up, row_down) = (&intensity[up * w..(up + 1) * w], &intensity[down * w..(down + 1) * w]);
            for u in 0..w {
                let (left, right) = (u.saturating_sub(1), (u + 1).min(w - 1));
                let c = row[u];
                // Laplacian high-pass (4-neighbour), edges replicated.
                let lap = row[left] + row[right] + row_up[u] + row_down[u] - 4.0 * c;
                let s = c - lw * lap;
                let (f0, a) = col_w[u];
                let f1 = (f0 + 1).min(gw - 1);
                // Means extrapolate linearly past the outer knots; spreads are held constant there.
                let lerp = |g: &[f32], a: f32, b: f32| {
                    let top = g[g0 * gw + f0] + a * (g[g0 * gw + f1] - g[g0 * gw + f0]);
                    let bottom = g[g1 * gw + f0] + a * (g[g1 * gw + f1] - g[g1 * gw + f0]);
                    top + b * (bottom - top)
                };
                let mean = lerp(gm, a, b);
                out[u] = match mode {
                    UvNormalisation::LocalContrast => (s - mean) / lerp(gs, a.clamp(0.0, 1.0), b.clamp(0.0, 1.0)).max(min_std),
                    UvNormalisation::FlatField => s / mean.max(min_std) - 1.0,
                    UvNormalisation::None => s,
                };
            }
        });
    }

    fn block_statistics(&mut self, intensity: &[f32]) {
        let (w, b, gw) = (self.width, self.config.block_px.max(1), self.grid_w);
        let h = self.height;
        (self.block_sum.par_chunks_mut(gw), self.block_sq.par_chunks_mut(gw), self.block_n.par_chunks_mut(gw))
            .into_par_iter()
            .enumerate()
            .for_each(|(by, (sum, sq, n))| {
                sum.fill(0.0);
                sq.fill(0.0);
                n.fill(0);
                for v in by * b..((by + 1) * b).min(h) {
                    let row = &intensity[v * w..(v + 1) * w];
                    for (bx, chunk) in row.chunks(b).enumerate() {
                        let (mut s, mut q, mut k) = (0.0f64, 0.0f64, 0u32);
                        for &x in chunk {
                            if x.is_finite() {
                                s += x as f64;
                                q += x as f64 * x as f64;
                                k += 1;
                            }
                        }
                        sum[bx] += s;
                        sq[bx] += q;
                        n[bx] += k;
                    }
                }
            });
    }

    fn pool_blocks(&mut self) {
        let (gw, gh) = (self.grid_w, self.grid_h);
        for gy in 0..gh {
            for gx in 0..gw {
                let (mut s, mut q, mut k) = (0.0f64, 0.0f64, 0u64);
                for y in gy.saturating_sub(1)..(gy + 2).min(gh) {
                    for x in gx.saturating_sub(1)..(gx + 2).min(gw) {
                        let i = y * gw + x;
                        s += self.block_sum[i];
                        q += self.block_sq[i];
                        k += self.block_n[i] as u64;
                    }
                }
                let i = gy * gw + gx;
                if k == 0 {
                    self.grid_mean[i] = f32::NAN;
                    self.grid_std[i] = f32::NAN;
                } else {
                    let mean = s / k as f64;
                    self.grid_mean[i] = mean as f32;
                    self.grid_std[i] = (q / k as f64 - mean * mean).max(0.0).sqrt() as f32;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    #[test]
    fn a_faint_spot_on_an_uneven_background_stands_out() {
        let (w, h) = (96, 64);
        // Background brightening 4x left to right (uneven UV lighting), slight sensor noise, and
        // a faint 3x3 spot.
        let img = image(w, h, |u, v| {
            let bg = 10.0 + 30.0 * u as f32 / w as f32 + ((u * 7 + v * 13) % 5) as f32 * 0.05;
            let spot = if (20..23).contains(&u) && (30..33).contains(&v) { 6.0 } else { 0.0 };
            bg + spot
        });
        let mut p = UvPreprocessor::new(w, h, &UvPreprocessConfig { min_std: 0.5, ..Default::default() });
        p.process(&img);
        let s = p.score();
        let spot = s[31 * w + 21];
        let elsewhere = s.iter().enumerate().filter(|(i, _)| !((18..25).contains(&(i % w)) && (28..35).contains(&(i / w))));
        let max_else = elsewhere.map(|(_, &x)| x).fold(f32::MIN, f32::max);
        let arg = s.iter().enumerate().filter(|(i, _)| !((18..25).contains(&(i % w)) && (28..35).contains(&(i / w)))).max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| (i % w, i / w));
        assert!(spot > 2.0 * max_else, "spot {spot} vs background max {max_else} at {arg:?}");
        // The same image processed twice gives the same score (no state leaks between frames).
        let before = s.to_vec();
        p.process(&img);
        assert_eq!(before, p.score());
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
}

//! Local contrast normalisation: each pixel as a z-score against the mean and standard deviation
//! of a square window around it, so vignetting, a warm background or weak contrast do not need
//! one global threshold.

use sensors::Image;

/// Smallest standard deviation (in input grey units) used as a divisor, so flat regions stay near 0.
const MIN_STD_FRACTION: f64 = 1e-3;

/// Summed-area tables of an image and of its square, for O(1) window means and variances.
struct Integral {
    w: usize,
    h: usize,
    sum: Vec<f64>,
    sq: Vec<f64>,
}

impl Integral {
    fn new(img: &Image<f32>) -> Self {
        let (w, h) = (img.width as usize, img.height as usize);
        let mut sum = vec![0.0; (w + 1) * (h + 1)];
        let mut sq = vec![0.0; (w + 1) * (h + 1)];
        for v in 0..h {
            let (mut rs, mut rq) = (0.0, 0.0);
            for u in 0..w {
                let x = img.data[v * w + u] as f64;
                rs += x;
                rq += x * x;
                sum[(v + 1) * (w + 1) + u + 1] = sum[v * (w + 1) + u + 1] + rs;
                sq[(v + 1) * (w + 1) + u + 1] = sq[v * (w + 1) + u + 1] + rq;
            }
        }
        Integral { w, h, sum, sq }
    }

    /// Mean and variance over the window of half-size `r` around (u, v), clipped to the image.
    fn stats(&self, u: usize, v: usize, r: usize) -> (f64, f64) {
        let (u0, v0) = (u.saturating_sub(r), v.saturating_sub(r));
        let (u1, v1) = ((u + r + 1).min(self.w), (v + r + 1).min(self.h));
        let s = self.w + 1;
        let a = |t: &Vec<f64>| t[v1 * s + u1] - t[v0 * s + u1] - t[v1 * s + u0] + t[v0 * s + u0];
        let n = ((u1 - u0) * (v1 - v0)) as f64;
        let mean = a(&self.sum) / n;
        let var = (a(&self.sq) / n - mean * mean).max(0.0);
        (mean, var)
    }
}

/// The image normalised at several window half-sizes (pixels): one z-score image per window.
pub fn normalise_multiscale(img: &Image<f32>, half_windows: &[usize]) -> Vec<Image<f32>> {
    let integral = Integral::new(img);
    let (lo, hi) = img.data.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let min_std = ((hi - lo).max(1e-6) as f64) * MIN_STD_FRACTION;
    half_windows
        .iter()
        .map(|&r| {
            let (w, h) = (img.width as usize, img.height as usize);
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                for u in 0..w {
                    let (mean, var) = integral.stats(u, v, r);
                    out.push(((img.data[v * w + u] as f64 - mean) / var.sqrt().max(min_std)) as f32);
                }
            }
            Image { width: img.width, height: img.height, data: out }
        })
        .collect()
}

/// Window half-sizes for an image: from a third of the larger side down to a few pixels, so both
/// large holes (hundreds of pixels) and a 160x120 thermal camera's few-pixel holes are covered.
pub fn default_half_windows(width: u32, height: u32) -> Vec<usize> {
    let big = width.max(height) as usize;
    let mut out = Vec::new();
    let mut r = (big / 6).max(4);
    while r >= 4 {
        out.push(r);
        r /= 2;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vignetting_is_removed() {
        // A ramp from 50 to 200 with a dark square: the square is strongly negative everywhere.
        let (w, h) = (64u32, 48u32);
        let mut img = Image::filled(w, h, 0.0f32);
        for v in 0..h as usize {
            for u in 0..w as usize {
                let base = 50.0 + 150.0 * u as f32 / w as f32;
                let hole = (28..36).contains(&u) && (20..28).contains(&v);
                img.data[v * w as usize + u] = if hole { base * 0.5 } else { base };
            }
        }
        let z = &normalise_multiscale(&img, &[8])[0];
        assert!(*z.at(31, 23) < -1.5, "hole z = {}", z.at(31, 23));
        assert!(z.at(5, 5).abs() < 1.0 && z.at(60, 40).abs() < 1.0);
    }
}

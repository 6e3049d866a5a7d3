//! Sensor models shared by the room and board renderers: optical blur, vignetting, read and
//! shot noise, NETD, depth noise and quantisation.

use serde::{Deserialize, Serialize};

use rayon::prelude::*;

use super::noise::{round_fast, NormalStream};
use crate::frames::Image;

/// Noise and optics of the three cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SensorModelConfig {
    /// Depth noise coefficient: sigma_z = this * z^2, metres per metre^2 (default 0.0015).
    pub depth_sigma_per_z2: f64,
    /// Nearest measured depth in metres (default 0.2).
    pub depth_min_m: f64,
    /// Farthest measured depth in metres (default 6.0).
    pub depth_max_m: f64,
    /// Depth is dropped where the ray meets the surface more grazing than this, degrees from the normal (default 78).
    pub depth_max_incidence_deg: f64,
    /// Depth is dropped next to a depth jump larger than this fraction of the depth (default 0.06).
    pub depth_edge_jump_fraction: f64,
    /// RGB read noise, 8-bit counts, 1 sigma (default 2.0).
    pub rgb_noise_counts: f64,
    /// RGB optical blur, Gaussian sigma in pixels (default 0.6).
    pub rgb_blur_px: f64,
    /// RGB vignetting: fractional fall-off at the image corner (default 0.25).
    pub rgb_vignetting: f64,
    /// Thermal noise-equivalent temperature difference, kelvin, 1 sigma (default 0.05).
    pub thermal_netd_k: f64,
    /// Thermal optical blur, Gaussian sigma in pixels (default 1.0).
    pub thermal_blur_px: f64,
    /// UV photo-electrons per 8-bit count (shot noise: variance = counts / gain) (default 0.6).
    pub uv_electrons_per_count: f64,
    /// UV read noise, counts, 1 sigma (default 1.5).
    pub uv_read_noise_counts: f64,
    /// UV dark level (black offset), counts (default 3.0).
    pub uv_dark_counts: f64,
    /// UV optical blur, Gaussian sigma in pixels (default 0.8).
    pub uv_blur_px: f64,
}

impl Default for SensorModelConfig {
    fn default() -> Self {
        SensorModelConfig {
            depth_sigma_per_z2: 0.0015,
            depth_min_m: 0.2,
            depth_max_m: 6.0,
            depth_max_incidence_deg: 78.0,
            depth_edge_jump_fraction: 0.06,
            rgb_noise_counts: 2.0,
            rgb_blur_px: 0.6,
            rgb_vignetting: 0.25,
            thermal_netd_k: 0.05,
            thermal_blur_px: 1.0,
            uv_electrons_per_count: 0.6,
            uv_read_noise_counts: 1.5,
            uv_dark_counts: 3.0,
            uv_blur_px: 0.8,
        }
    }
}

/// Separable Gaussian blur of a single-channel image (edges clamped); `sigma_px <= 0` is a no-op.
pub fn gaussian_blur(img: &Image<f32>, sigma_px: f64) -> Image<f32> {
    if sigma_px <= 0.0 || img.is_empty() {
        return img.clone();
    }
    let radius = (3.0 * sigma_px).ceil() as i64;
    let kernel: Vec<f32> = (-radius..=radius).map(|k| (-(k * k) as f64 / (2.0 * sigma_px * sigma_px)).exp() as f32).collect();
    let sum: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / sum).collect();
    let (w, h) = (img.width as i64, img.height as i64);
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0.0f32; src.len()];
        out.par_chunks_mut(w as usize).enumerate().for_each(|(v, row)| {
            let v = v as i64;
            let inside_v = v >= radius && v + radius < h;
            for u in 0..w {
                let mut acc = 0.0f32;
                if horizontal && u >= radius && u + radius < w {
                    // Away from the borders: no clamping (same taps, same order, same sums).
                    let base = (v * w + u - radius) as usize;
                    for (kv, s) in kernel.iter().zip(&src[base..base + kernel.len()]) {
                        acc += kv * s;
                    }
                } else if !horizontal && inside_v {
                    let mut idx = ((v - radius) * w + u) as usize;
                    for kv in &kernel {
                        acc += kv * src[idx];
                        idx += w as usize;
                    }
                } else {
                    for (k, kv) in kernel.iter().enumerate() {
                        let d = k as i64 - radius;
                        let (uu, vv) = if horizontal { ((u + d).clamp(0, w - 1), v) } else { (u, (v + d).clamp(0, h - 1)) };
                        acc += kv * src[(vv * w + uu) as usize];
                    }
                }
                row[u as usize] = acc;
            }
        });
        out
    };
    let tmp = pass(&img.data, true);
    Image { width: img.width, height: img.height, data: pass(&tmp, false) }
}

/// Blurs each channel of a three-channel float image.
pub fn gaussian_blur3(img: &Image<[f32; 3]>, sigma_px: f64) -> Image<[f32; 3]> {
    let chans: Vec<Image<f32>> = (0..3)
        .into_par_iter()
        .map(|c| {
            gaussian_blur(&Image { width: img.width, height: img.height, data: img.data.par_iter().map(|p| p[c]).collect() }, sigma_px)
        })
        .collect();
    let data = (0..img.len()).into_par_iter().map(|i| [chans[0].data[i], chans[1].data[i], chans[2].data[i]]).collect();
    Image { width: img.width, height: img.height, data }
}

/// Relative brightness at pixel (u, v) of a lens that loses `falloff` of its light in the corners.
#[inline]
pub fn vignetting(u: f64, v: f64, width: u32, height: u32, falloff: f64) -> f64 {
    let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
    let r2 = ((u - cx).powi(2) + (v - cy).powi(2)) / (cx * cx + cy * cy);
    1.0 - falloff * r2
}

/// RGB camera response: blur, vignetting, read noise and 8-bit quantisation of a linear image in counts.
pub fn rgb_response(linear: &Image<[f32; 3]>, cfg: &SensorModelConfig, seed: u64) -> Image<[u8; 3]> {
    let blurred = gaussian_blur3(linear, cfg.rgb_blur_px);
    let w = (linear.width as usize).max(1);
    let mut out = vec![[0u8; 3]; linear.len()];
    out.par_chunks_mut(w).zip(blurred.data.par_chunks(w)).enumerate().for_each(|(v, (row, src))| {
        let mut rng = NormalStream::keyed(seed, 0x5C, v as u64);
        for (u, (px, p)) in row.iter_mut().zip(src).enumerate() {
            let g = vignetting(u as f64, v as f64, linear.width, linear.height, cfg.rgb_vignetting);
            for c in 0..3 {
                let val = p[c] as f64 * g + cfg.rgb_noise_counts * rng.sample();
                px[c] = round_fast(val).clamp(0.0, 255.0) as u8;
            }
        }
    });
    Image { width: linear.width, height: linear.height, data: out }
}

/// Thermal camera response: optical blur then NETD noise, kelvin in, kelvin out.
pub fn thermal_response(kelvin: &Image<f32>, cfg: &SensorModelConfig, seed: u64) -> Image<f32> {
    let mut out = gaussian_blur(kelvin, cfg.thermal_blur_px);
    let w = (out.width as usize).max(1);
    out.data.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        let mut rng = NormalStream::keyed(seed, 0x7E, v as u64);
        for t in row.iter_mut() {
            *t += (cfg.thermal_netd_k * rng.sample()) as f32;
        }
    });
    out
}

/// UV camera response: blur, dark level, shot noise (Poisson, normal approximation) and read
/// noise on an expected signal in 8-bit counts; result clamped to `[0, 255]`.
pub fn uv_response(expected: &Image<f32>, cfg: &SensorModelConfig, seed: u64) -> Image<f32> {
    let mut out = gaussian_blur(expected, cfg.uv_blur_px);
    let w = (out.width as usize).max(1);
    out.data.par_chunks_mut(w).enumerate().for_each(|(row_i, row)| {
        let mut rng = NormalStream::keyed(seed, 0x0F, row_i as u64);
        for c in row.iter_mut() {
            let signal = (*c as f64).max(0.0) + cfg.uv_dark_counts;
            let shot_sigma = (signal / cfg.uv_electrons_per_count.max(1e-9)).sqrt() * cfg.uv_electrons_per_count;
            let v = signal + shot_sigma * rng.sample() + cfg.uv_read_noise_counts * rng.sample();
            *c = round_fast(v).clamp(0.0, 255.0) as f32;
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_mean_and_spreads_an_impulse() {
        let mut img = Image::filled(21, 21, 0.0f32);
        img.data[10 * 21 + 10] = 1.0;
        let b = gaussian_blur(&img, 1.0);
        let sum: f32 = b.data.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4);
        assert!((b.data[10 * 21 + 10] - 0.159).abs() < 0.01); // 1 / (2 pi sigma^2)
    }

    #[test]
    fn thermal_noise_is_netd() {
        let img = Image::filled(100, 100, 300.0f32);
        let cfg = SensorModelConfig::default();
        let out = thermal_response(&img, &cfg, 5);
        let n = out.len() as f64;
        let var = out.data.iter().map(|&t| (t as f64 - 300.0).powi(2)).sum::<f64>() / n;
        assert!((var.sqrt() - 0.05).abs() < 0.003, "sigma {}", var.sqrt());
    }
}

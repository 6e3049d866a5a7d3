//! Highlighting per the paper's eq. 7: a point is "hot" when its temperature exceeds
//! v_thres_thermal and a UV trace when its UV score exceeds v_thres_uv. Thresholds are fixed or
//! taken from the frame: thermal = robust ambient (median) + delta; UV = median + z * robust
//! spread (1.4826 * MAD) of the score.

use super::config::{HighlightConfig, ThresholdMode};

/// Scale from the median absolute deviation to the standard deviation of a normal distribution.
const MAD_TO_SIGMA: f32 = 1.4826;

/// Thresholds chosen for one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Thresholds {
    /// v_thres_thermal, kelvin (None without a thermal frame or without finite pixels).
    pub thermal_k: Option<f32>,
    /// Robust ambient temperature of the thermal frame (median), kelvin.
    pub ambient_k: Option<f32>,
    /// v_thres_uv, in UV score units (None without a UV frame).
    pub uv: Option<f32>,
}

/// Picks eq. 7's thresholds from the config and the frame, reusing `scratch` for the statistics.
#[derive(Debug, Clone, Default)]
pub struct ThresholdPicker {
    /// The finite samples.
    scratch: Vec<f32>,
    /// Their [`total_order_key`]s (reordered by [`select_key`]).
    keys: Vec<u32>,
}

impl ThresholdPicker {
    /// A picker with buffers for images of up to `max_pixels` pixels.
    pub fn new(max_pixels: usize) -> Self {
        ThresholdPicker { scratch: Vec::with_capacity(max_pixels + 1), keys: Vec::with_capacity(max_pixels) }
    }

    /// The thermal threshold (and ambient) from a kelvin image.
    pub fn thermal(&mut self, config: &HighlightConfig, kelvin: &[f32]) -> (Option<f32>, Option<f32>) {
        let ambient = self.median_of(kelvin, config.stats_max_samples, false).map(|(m, _)| m);
        let thr = match config.thermal_mode {
            ThresholdMode::Fixed => Some(config.thermal_threshold_k),
            ThresholdMode::Auto => ambient.map(|a| a + config.thermal_delta_k),
        };
        (thr, ambient)
    }

    /// The UV threshold from the UV score image.
    pub fn uv(&mut self, config: &HighlightConfig, score: &[f32]) -> Option<f32> {
        match config.uv_mode {
            ThresholdMode::Fixed => Some(config.uv_threshold),
            ThresholdMode::Auto => {
                let (median, mad) = self.median_of(score, config.stats_max_samples, true)?;
                Some(median + config.uv_z * (MAD_TO_SIGMA * mad).max(config.uv_min_spread))
            }
        }
    }

    /// Median and (when `with_mad`, else 0) median absolute deviation of the finite values
    /// among at most `max_samples` entries taken evenly; the median is the sample of rank
    /// `len / 2` in [`f32::total_cmp`]'s order.
    fn median_of(&mut self, values: &[f32], max_samples: usize, with_mad: bool) -> Option<(f32, f32)> {
        let stride = values.len().div_ceil(max_samples.max(1)).max(1);
        // Branch-free compaction of the finite samples (a NaN or infinite sample's slot is
        // overwritten by the next one).
        let n = values.len().div_ceil(stride);
        self.scratch.resize(n + 1, 0.0);
        let mut m = 0;
        for i in 0..n {
            let x = values[i * stride];
            self.scratch[m] = x;
            m += x.is_finite() as usize;
        }
        self.scratch.truncate(m);
        if self.scratch.is_empty() {
            return None;
        }
        let mid = self.scratch.len() / 2;
        self.keys.clear();
        self.keys.extend(self.scratch.iter().map(|&x| total_order_key(x)));
        let median = from_total_order_key(select_key(&mut self.keys, mid));
        if !with_mad {
            return Some((median, 0.0));
        }
        self.keys.clear();
        self.keys.extend(self.scratch.iter().map(|&x| total_order_key((x - median).abs())));
        let mad = from_total_order_key(select_key(&mut self.keys, mid));
        Some((median, mad))
    }
}

/// An unsigned integer whose order is [`f32::total_cmp`]'s order of the floats (negative
/// floats bit-inverted, the sign bit of the others set).
#[inline]
fn total_order_key(x: f32) -> u32 {
    let b = x.to_bits();
    b ^ (((b as i32) >> 31) as u32 | 0x8000_0000)
}

/// The float of a [`total_order_key`].
#[inline]
fn from_total_order_key(k: u32) -> f32 {
    f32::from_bits(k ^ (((!k as i32) >> 31) as u32 | 0x8000_0000))
}

/// Bits of the key per pass of [`select_key`], from the top.
const SELECT_PASSES: [(u32, u32); 3] = [(21, 11), (10, 11), (0, 10)];

/// The key of rank `k` (0-based, below `keys.len()`) of `keys`, by an exact radix select: per
/// pass a histogram of 11 (or 10) bits picks the bucket holding rank `k`, and the keys of that
/// bucket are moved to the front (the order of `keys` is lost). O(len), no allocation.
fn select_key(keys: &mut [u32], mut k: usize) -> u32 {
    debug_assert!(k < keys.len());
    let mut hist = [0u32; 1 << 11];
    let (mut n, mut key) = (keys.len(), 0u32);
    for (pass, &(shift, bits)) in SELECT_PASSES.iter().enumerate() {
        let mask = (1u32 << bits) - 1;
        let hist = &mut hist[..1 << bits];
        hist.fill(0);
        for &x in &keys[..n] {
            hist[((x >> shift) & mask) as usize] += 1;
        }
        let mut bucket = 0;
        while k >= hist[bucket] as usize {
            k -= hist[bucket] as usize;
            bucket += 1;
        }
        key |= (bucket as u32) << shift;
        if pass + 1 < SELECT_PASSES.len() {
            // Branch-free compaction of the bucket's keys to the front.
            let mut m = 0;
            for i in 0..n {
                let x = keys[i];
                keys[m] = x;
                m += (((x >> shift) & mask) == bucket as u32) as usize;
            }
            n = m;
        }
    }
    key
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_thermal_is_ambient_plus_delta_despite_a_hot_spot() {
        let mut img = vec![294.0f32; 1000];
        for x in img.iter_mut().take(100) {
            *x = 309.0; // a hand print on 10 % of the frame
        }
        img[500] = f32::NAN;
        let cfg = HighlightConfig { stats_max_samples: 1 << 20, ..Default::default() };
        let (thr, amb) = ThresholdPicker::new(1000).thermal(&cfg, &img);
        assert_eq!(amb, Some(294.0));
        assert_eq!(thr, Some(297.0));
        let fixed = HighlightConfig { thermal_mode: ThresholdMode::Fixed, ..cfg.clone() };
        assert_eq!(ThresholdPicker::default().thermal(&fixed, &img).0, Some(303.15));
        assert_eq!(ThresholdPicker::default().thermal(&cfg, &[f32::NAN; 4]), (None, None));
    }

    #[test]
    fn radix_select_is_select_nth_in_total_order() {
        let mut x: Vec<f32> = (0..5000).map(|i| ((i * 7919) % 1013) as f32 * 0.37 - 150.0).collect();
        x.extend([0.0, -0.0, f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 1e-40, -1e-40, f32::MAX, f32::MIN]);
        x.extend([294.15f32; 700]); // a run of equal keys
        for &v in &x {
            assert_eq!(from_total_order_key(total_order_key(v)).to_bits(), v.to_bits());
        }
        let mut sorted = x.clone();
        sorted.sort_by(f32::total_cmp);
        for k in [0, 1, 17, x.len() / 2, x.len() - 300, x.len() - 1] {
            let mut keys: Vec<u32> = x.iter().map(|&v| total_order_key(v)).collect();
            assert_eq!(from_total_order_key(select_key(&mut keys, k)).to_bits(), sorted[k].to_bits(), "rank {k}");
        }
    }

    #[test]
    fn auto_uv_is_a_robust_z_score() {
        // 100 each of 0..=10 (median 5, MAD 3) plus ten bright traces that must not move it.
        let mut s: Vec<f32> = (0..1100).map(|i| (i % 11) as f32).collect();
        s.extend([100.0f32; 10]);
        let cfg = HighlightConfig { stats_max_samples: 1 << 20, ..Default::default() };
        let thr = ThresholdPicker::default().uv(&cfg, &s).expect("threshold");
        assert!((thr - (5.0 + 4.0 * 1.4826 * 3.0)).abs() < 1e-4, "{thr}");
        // A uniform score falls back to the minimum spread.
        let flat = ThresholdPicker::default().uv(&cfg, &[0.0; 50]).expect("threshold");
        assert!((flat - 4.0 * 0.5).abs() < 1e-6);
    }
}

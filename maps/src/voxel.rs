//! One voxel's statistics: geometry (hits, centroid, mean normal, mean colour), temperature
//! (Welford mean and variance, min, max, first and last seen, a recency-weighted mean, times hot)
//! and UV (mean intensity and score, max score, times highlighted, first and last seen).
//!
//! Every spectral count is a count of *frames*: a voxel is updated once per integrated frame
//! with the mean of the points of that frame that fell into it. So `thermal.count` is the number
//! of frames in which the voxel was inside the thermal camera's view and visible (SEEN_THERMAL),
//! `thermal.hot_count` the number of those frames in which it was hot, and likewise for UV:
//! `highlighted / count` is a true ratio of frames, not of points. A point seen at a glancing
//! angle (past `MapConfig::max_uv_incidence_deg` / `max_thermal_incidence_deg`) is not a
//! spectral observation: a frame that saw the voxel only that way does not count.
//!
//! Storage is quantised to 56 bytes where it loses nothing that matters: centroid offsets as
//! u8 fixed point (1/255 voxel, 40 um at 1 cm, far below depth noise; rounded with a
//! deterministic dither so the running mean stays unbiased), normals as i16 fixed point, min/max in centikelvin (u16), the
//! variance, the recency-weighted mean's offset and the UV means as f16, counts as saturating u16,
//! stamps as f32 seconds since the map's start. Means of the temperature stay f32 (0.01 K at 300 K).

use half::f16;

use crate::fastmath::round_i32;
use crate::half8::{Half8, SoftHalf};

/// Kelvin per unit of the stored min/max temperature (centikelvin).
const CK: f32 = 0.01;
/// Units of the stored min/max temperature per kelvin.
const PER_K: f32 = 100.0;
/// Lanes of the f16 fields in `Voxel::update`'s one-conversion batch: the recency-weighted
/// mean's offset (kelvin), the temperature variance (kelvin^2), the mean UV intensity, the mean
/// UV score and the largest UV score.
const F_RECENT: usize = 0;
/// See [`F_RECENT`].
const F_VAR: usize = 1;
/// See [`F_RECENT`].
const F_UV_MEAN: usize = 2;
/// See [`F_RECENT`].
const F_UV_SCORE: usize = 3;
/// See [`F_RECENT`].
const F_UV_MAX: usize = 4;
/// Stored normal component (i16 fixed point) to its value: 1 / 32767.
const NORMAL_UNIT: f32 = 1.0 / 32767.0;
/// A stored centroid coordinate (u8 fixed point, 1/255 voxel) to voxel units: entry `c` is `c / 255` exactly as divided.
const CENTROID_UNIT: [f32; 256] = {
    let mut t = [0f32; 256];
    let mut c = 0;
    while c < 256 {
        t[c] = c as f32 / 255.0;
        c += 1;
    }
    t
};

/// One frame's aggregate of the points that fell into one voxel (built by the integrator).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameSample {
    /// Points with valid depth in the voxel this frame.
    pub points: u32,
    /// Sum of the points' offsets from the voxel's minimum corner, in voxel units.
    pub offset_sum: [f32; 3],
    /// Points with a usable normal.
    pub normal_points: u32,
    /// Sum of their unit normals (world frame).
    pub normal_sum: [f32; 3],
    /// Sum of the points' RGB colours (0-255 per channel).
    pub rgb_sum: [f32; 3],
    /// Points the thermal camera observed (SEEN_THERMAL with a finite temperature).
    pub thermal_points: u32,
    /// Sum of their temperatures, kelvin.
    pub temperature_sum: f64,
    /// Of those, points flagged HOT.
    pub hot_points: u32,
    /// Points the UV camera observed (SEEN_UV with a finite score).
    pub uv_points: u32,
    /// Sum of their UV intensities (the UV image's units).
    pub uv_sum: f64,
    /// Sum of their UV scores.
    pub uv_score_sum: f64,
    /// Largest UV score among them.
    pub uv_score_max: f32,
    /// Of those, points flagged UV_HIGHLIGHT.
    pub highlight_points: u32,
}

/// Temperature statistics of one voxel, decoded to SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThermalStats {
    /// Frames in which the thermal camera saw the voxel (in view and visible).
    pub count: u16,
    /// Mean over those frames, kelvin.
    pub mean_k: f32,
    /// Population variance over those frames, kelvin^2.
    pub variance_k2: f32,
    /// Lowest frame temperature, kelvin (0.01 K resolution).
    pub min_k: f32,
    /// Highest frame temperature, kelvin (0.01 K resolution).
    pub max_k: f32,
    /// First frame seen, seconds since the map's start.
    pub first_seen_s: f32,
    /// Last frame seen, seconds since the map's start.
    pub last_seen_s: f32,
    /// Recency-weighted mean, kelvin: old frames are down-weighted by exp(-age / time constant).
    pub recent_mean_k: f32,
    /// Frames in which the voxel was hot (at least the vote fraction of its points flagged HOT).
    pub hot_count: u16,
}

/// UV statistics of one voxel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UvStats {
    /// Frames in which the UV camera saw the voxel (in view and visible).
    pub count: u16,
    /// Mean UV intensity over those frames (the UV image's units).
    pub mean_intensity: f32,
    /// Mean UV score over those frames.
    pub mean_score: f32,
    /// Largest UV score seen.
    pub max_score: f32,
    /// Frames in which the voxel was highlighted (at least the vote fraction of its points flagged UV_HIGHLIGHT).
    pub highlighted: u16,
    /// First frame seen, seconds since the map's start.
    pub first_seen_s: f32,
    /// Last frame seen, seconds since the map's start.
    pub last_seen_s: f32,
}

impl UvStats {
    /// Highlighted frames / observed frames (0 when never observed).
    pub fn highlight_ratio(&self) -> f32 {
        if self.count == 0 {
            0.0
        } else {
            self.highlighted as f32 / self.count as f32
        }
    }
}

impl ThermalStats {
    /// Hot frames / observed frames (0 when never observed).
    pub fn hot_ratio(&self) -> f32 {
        if self.count == 0 {
            0.0
        } else {
            self.hot_count as f32 / self.count as f32
        }
    }
}

/// How frame samples update a voxel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateParams {
    /// Time constant of the recency-weighted temperature mean, seconds.
    pub recency_time_constant_s: f32,
    /// Fraction of a voxel's observed points that must be flagged HOT / UV_HIGHLIGHT for the frame to count as hot / highlighted.
    pub vote_fraction: f32,
}

/// The stored, quantised statistics of one occupied voxel (56 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Voxel {
    pub(crate) t_mean_k: f32,
    pub(crate) t_first_s: f32,
    pub(crate) t_last_s: f32,
    pub(crate) uv_first_s: f32,
    pub(crate) uv_last_s: f32,
    pub(crate) hits: u16,
    pub(crate) normal: [i16; 3],
    pub(crate) t_count: u16,
    pub(crate) t_hot: u16,
    pub(crate) t_min_ck: u16,
    pub(crate) t_max_ck: u16,
    pub(crate) t_recent_delta: f16,
    pub(crate) t_var: f16,
    pub(crate) uv_count: u16,
    pub(crate) uv_highlighted: u16,
    pub(crate) uv_mean: f16,
    pub(crate) uv_score_mean: f16,
    pub(crate) uv_score_max: f16,
    pub(crate) centroid: [u8; 3],
    pub(crate) rgb: [u8; 3],
}

/// Bytes of one voxel in memory and in the `.smap` file.
pub const VOXEL_BYTES: usize = 56;

impl Default for Voxel {
    fn default() -> Self {
        Voxel {
            t_mean_k: 0.0,
            t_first_s: 0.0,
            t_last_s: 0.0,
            uv_first_s: 0.0,
            uv_last_s: 0.0,
            hits: 0,
            centroid: [128; 3],
            normal: [0; 3],
            t_count: 0,
            t_hot: 0,
            t_min_ck: 0,
            t_max_ck: 0,
            t_recent_delta: f16::ZERO,
            t_var: f16::ZERO,
            uv_count: 0,
            uv_highlighted: 0,
            uv_mean: f16::ZERO,
            uv_score_mean: f16::ZERO,
            uv_score_max: f16::ZERO,
            rgb: [0; 3],
        }
    }
}

fn sat_add(a: u16, b: u32) -> u16 {
    (a as u32 + b).min(u16::MAX as u32) as u16
}

fn ck(k: f32) -> u16 {
    round_i32(k * PER_K).clamp(0, u16::MAX as i32) as u16
}

/// Six deterministic dithers in [0, 1) (10 bits each) from one hash of a voxel's key and its
/// hit count, so that centroid and colour means rounded to 8 bits stay unbiased instead of
/// sticking: entries 0-2 for the centroid, 3-5 for the colour.
fn dithers(seed: u64) -> [f32; 6] {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    const SCALE: f32 = 1.0 / 1024.0;
    // Through u32: a u64 -> f32 conversion is a branchy sequence on x86-64, a u32 one is not.
    [0, 10, 20, 30, 40, 50].map(|s| ((z >> s) & 1023) as u32 as f32 * SCALE)
}

/// Weight of a new frame in the recency-weighted mean: `1 - exp(-dt / tau)` for `dt` seconds
/// since the voxel's last frame and time constant `tau` seconds, but at least `inv_n` (one over
/// the frame count, so it never moves slower than the plain mean).
#[inline]
fn recency_weight(dt: f32, tau: f32, inv_n: f32) -> f32 {
    let age = dt / tau.max(1e-3);
    // 1 - e^-a <= a, and the computed 1 - e^-a exceeds its exact value by under 2e-7 (expf is
    // within one ulp of values <= 1, the subtraction exact or within half an ulp): when a falls
    // short of inv_n by more, the max is inv_n and the exponential is not needed (the common
    // case: a voxel seen again within seconds). The same value either way.
    if age + 1e-6 < inv_n {
        inv_n
    } else {
        (1.0 - (-age).exp()).max(inv_n)
    }
}

impl Voxel {
    /// Point hits (saturating at 65535).
    pub fn hits(&self) -> u16 {
        self.hits
    }

    /// Mean position of the points inside the voxel, as an offset from its minimum corner in voxel units ([0, 1]^3).
    pub fn centroid_offset(&self) -> [f32; 3] {
        self.centroid.map(|c| c as f32 / 255.0)
    }

    /// Mean surface normal (unit, world frame), or None if no point had a normal or they cancel out.
    pub fn normal(&self) -> Option<[f32; 3]> {
        let n = self.normal.map(|c| c as f32 / 32767.0);
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if len < 1e-3 {
            None
        } else {
            Some(n.map(|c| c / len))
        }
    }

    /// Length of the un-normalised mean normal (1 when all normals agree, near 0 when they disagree).
    pub fn normal_agreement(&self) -> f32 {
        let n = self.normal.map(|c| c as f32 / 32767.0);
        (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
    }

    /// Mean RGB colour.
    pub fn rgb(&self) -> [u8; 3] {
        self.rgb
    }

    /// Temperature statistics.
    pub fn thermal(&self) -> ThermalStats {
        ThermalStats {
            count: self.t_count,
            mean_k: self.t_mean_k,
            variance_k2: self.t_var.to_f32(),
            min_k: self.t_min_ck as f32 * CK,
            max_k: self.t_max_ck as f32 * CK,
            first_seen_s: self.t_first_s,
            last_seen_s: self.t_last_s,
            recent_mean_k: self.t_mean_k + self.t_recent_delta.to_f32(),
            hot_count: self.t_hot,
        }
    }

    /// UV statistics.
    pub fn uv(&self) -> UvStats {
        UvStats {
            count: self.uv_count,
            mean_intensity: self.uv_mean.to_f32(),
            mean_score: self.uv_score_mean.to_f32(),
            max_score: self.uv_score_max.to_f32(),
            highlighted: self.uv_highlighted,
            first_seen_s: self.uv_first_s,
            last_seen_s: self.uv_last_s,
        }
    }

    /// Folds one frame's sample (taken at `t_s` seconds since the map's start) into the voxel.
    /// `seed` identifies the voxel (for the colour dither).
    pub fn update(&mut self, s: &FrameSample, t_s: f32, p: &UpdateParams, seed: u64) {
        self.update_with(s, t_s, p, seed, SoftHalf);
    }

    /// [`Voxel::update`] with the f16 fields converted by `conv` (the same bits with any
    /// [`Half8`]). Always inlined, so that it is compiled for the instruction set of the
    /// integrator's fold (AVX2 and F16C where the CPU has them).
    #[inline(always)]
    pub fn update_with<H: Half8>(&mut self, s: &FrameSample, t_s: f32, p: &UpdateParams, seed: u64, conv: H) {
        if s.points == 0 {
            return;
        }
        self.update_geometry(s, seed);
        let (thermal, uv) = (s.thermal_points > 0, s.uv_points > 0);
        if !(thermal || uv) {
            return;
        }
        // The five f16 fields decoded in one slice conversion and encoded in one (one F16C
        // feature test and one vector instruction each way, instead of one per value); a field
        // is written back only when its statistic was updated, so its bits are never touched
        // otherwise.
        let h = [self.t_recent_delta, self.t_var, self.uv_mean, self.uv_score_mean, self.uv_score_max, f16::ZERO, f16::ZERO, f16::ZERO];
        let mut f = conv.to_f32(&h);
        if thermal {
            self.update_thermal(s, t_s, p, &mut f);
        }
        let raised = uv && self.update_uv(s, t_s, p, &mut f);
        let h = conv.to_f16(&f);
        if thermal {
            [self.t_recent_delta, self.t_var] = [h[F_RECENT], h[F_VAR]];
        }
        if uv {
            [self.uv_mean, self.uv_score_mean] = [h[F_UV_MEAN], h[F_UV_SCORE]];
        }
        if raised {
            self.uv_score_max = h[F_UV_MAX];
        }
    }

    #[inline(always)]
    fn update_geometry(&mut self, s: &FrameSample, seed: u64) {
        let new_hits = sat_add(self.hits, s.points);
        let n = s.points as f32;
        // Weight of this frame in the running mean; once saturated the mean becomes a slow moving
        // average. Means as products with one reciprocal (two divisions per update, not sixteen).
        let w = (n / new_hits as f32).min(1.0);
        let inv_n = 1.0 / n;
        let d6 = dithers(seed ^ ((self.hits as u64) << 48));
        for k in 0..3 {
            let d = d6[k];
            let old = CENTROID_UNIT[self.centroid[k] as usize];
            let new = old + w * (s.offset_sum[k] * inv_n - old);
            // In [0, 256) (or NaN): truncation is the floor, and `as` saturates at 255 like `min`.
            let c = new.clamp(0.0, 1.0) * 255.0 + d;
            self.centroid[k] = if c.is_nan() { 255 } else { c as u8 };
            let old_c = self.rgb[k] as f32;
            let new_c = old_c + w * (s.rgb_sum[k] * inv_n - old_c);
            let d = d6[k + 3];
            // `as u8` truncates toward zero and saturates: the same as floor, clamp to [0, 255], cast.
            self.rgb[k] = (new_c + d) as u8;
        }
        if s.normal_points > 0 {
            let inv_nn = 1.0 / s.normal_points as f32;
            for k in 0..3 {
                let old = self.normal[k] as f32 * NORMAL_UNIT;
                let new = old + w * (s.normal_sum[k] * inv_nn - old);
                self.normal[k] = round_i32(new.clamp(-1.0, 1.0) * 32767.0) as i16;
            }
        }
        self.hits = new_hits;
    }

    /// The temperature statistics; `f` holds the decoded f16 fields (see `F_RECENT`) and
    /// receives their new values.
    fn update_thermal(&mut self, s: &FrameSample, t_s: f32, p: &UpdateParams, f: &mut [f32; 8]) {
        let x = (s.temperature_sum / s.thermal_points as f64) as f32;
        let hot = s.hot_points as f32 >= p.vote_fraction * s.thermal_points as f32;
        if self.t_count == 0 {
            self.t_mean_k = x;
            f[F_VAR] = 0.0;
            self.t_min_ck = ck(x);
            self.t_max_ck = ck(x);
            self.t_first_s = t_s;
            self.t_last_s = t_s;
            f[F_RECENT] = 0.0;
            self.t_count = 1;
            self.t_hot = hot as u16;
            return;
        }
        let n_old = self.t_count as f32;
        let n = (n_old + 1.0).min(u16::MAX as f32);
        let inv_n = 1.0 / n;
        let recent_old = self.t_mean_k + f[F_RECENT];
        // Welford on the frame temperatures.
        let d = x - self.t_mean_k;
        let mean = self.t_mean_k + d * inv_n;
        let m2 = f[F_VAR] * n_old + d * (x - mean);
        self.t_mean_k = mean;
        f[F_VAR] = (m2 * inv_n).max(0.0);
        self.t_min_ck = self.t_min_ck.min(ck(x));
        self.t_max_ck = self.t_max_ck.max(ck(x));
        // Recency weighting: the old estimate decays with the time since it was last updated,
        // but never faster than the plain mean would move (so it equals the mean over a short burst).
        let dt = (t_s - self.t_last_s).max(0.0);
        let alpha = recency_weight(dt, p.recency_time_constant_s, inv_n);
        let recent = recent_old + alpha * (x - recent_old);
        f[F_RECENT] = recent - mean;
        self.t_first_s = self.t_first_s.min(t_s);
        self.t_last_s = self.t_last_s.max(t_s);
        self.t_count = sat_add(self.t_count, 1);
        self.t_hot = sat_add(self.t_hot, hot as u32);
    }

    /// The UV statistics; `f` as in `update_thermal`. Returns whether the maximum score was
    /// raised (`f[F_UV_MAX]` then holds the new one).
    fn update_uv(&mut self, s: &FrameSample, t_s: f32, p: &UpdateParams, f: &mut [f32; 8]) -> bool {
        let inv_np = 1.0 / s.uv_points as f64;
        let intensity = (s.uv_sum * inv_np) as f32;
        let score = (s.uv_score_sum * inv_np) as f32;
        let lit = s.highlight_points as f32 >= p.vote_fraction * s.uv_points as f32;
        if self.uv_count == 0 {
            f[F_UV_MEAN] = intensity;
            f[F_UV_SCORE] = score;
            f[F_UV_MAX] = s.uv_score_max;
            self.uv_first_s = t_s;
            self.uv_last_s = t_s;
            self.uv_count = 1;
            self.uv_highlighted = lit as u16;
            return true;
        }
        let inv_n = 1.0 / (self.uv_count as f32 + 1.0).min(u16::MAX as f32);
        let m = f[F_UV_MEAN];
        f[F_UV_MEAN] = m + (intensity - m) * inv_n;
        let m = f[F_UV_SCORE];
        f[F_UV_SCORE] = m + (score - m) * inv_n;
        let raised = s.uv_score_max > f[F_UV_MAX];
        if raised {
            f[F_UV_MAX] = s.uv_score_max;
        }
        self.uv_first_s = self.uv_first_s.min(t_s);
        self.uv_last_s = self.uv_last_s.max(t_s);
        self.uv_count = sat_add(self.uv_count, 1);
        self.uv_highlighted = sat_add(self.uv_highlighted, lit as u32);
        raised
    }

    /// Appends the voxel's [`VOXEL_BYTES`] little-endian bytes to `out` (the `.smap` encoding).
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut b = [0u8; VOXEL_BYTES];
        self.encode_into(&mut b);
        out.extend_from_slice(&b);
    }

    /// Writes the voxel's [`VOXEL_BYTES`] little-endian bytes (the `.smap` encoding) into `b`.
    #[inline]
    pub fn encode_into(&self, b: &mut [u8; VOXEL_BYTES]) {
        for (i, f) in [self.t_mean_k, self.t_first_s, self.t_last_s, self.uv_first_s, self.uv_last_s].into_iter().enumerate() {
            b[4 * i..4 * i + 4].copy_from_slice(&f.to_le_bytes());
        }
        let u16s = [
            self.hits,
            self.normal[0] as u16,
            self.normal[1] as u16,
            self.normal[2] as u16,
            self.t_count,
            self.t_hot,
            self.t_min_ck,
            self.t_max_ck,
            self.t_recent_delta.to_bits(),
            self.t_var.to_bits(),
            self.uv_count,
            self.uv_highlighted,
            self.uv_mean.to_bits(),
            self.uv_score_mean.to_bits(),
            self.uv_score_max.to_bits(),
        ];
        for (i, u) in u16s.into_iter().enumerate() {
            b[20 + 2 * i..22 + 2 * i].copy_from_slice(&u.to_le_bytes());
        }
        b[50..53].copy_from_slice(&self.centroid);
        b[53..56].copy_from_slice(&self.rgb);
    }

    /// Decodes a voxel from exactly [`VOXEL_BYTES`] bytes (the inverse of [`Voxel::encode`]).
    #[inline]
    pub fn decode(b: &[u8; VOXEL_BYTES]) -> Voxel {
        let f = |i: usize| f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
        let u = |i: usize| u16::from_le_bytes([b[20 + 2 * i], b[21 + 2 * i]]);
        Voxel {
            t_mean_k: f(0),
            t_first_s: f(1),
            t_last_s: f(2),
            uv_first_s: f(3),
            uv_last_s: f(4),
            hits: u(0),
            normal: [u(1) as i16, u(2) as i16, u(3) as i16],
            t_count: u(4),
            t_hot: u(5),
            t_min_ck: u(6),
            t_max_ck: u(7),
            t_recent_delta: f16::from_bits(u(8)),
            t_var: f16::from_bits(u(9)),
            uv_count: u(10),
            uv_highlighted: u(11),
            uv_mean: f16::from_bits(u(12)),
            uv_score_mean: f16::from_bits(u(13)),
            uv_score_max: f16::from_bits(u(14)),
            centroid: [b[50], b[51], b[52]],
            rgb: [b[53], b[54], b[55]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> UpdateParams {
        UpdateParams { recency_time_constant_s: 30.0, vote_fraction: 0.5 }
    }

    fn thermal_sample(t: f64, hot: bool) -> FrameSample {
        FrameSample {
            points: 4,
            offset_sum: [2.0; 3],
            thermal_points: 4,
            temperature_sum: 4.0 * t,
            hot_points: if hot { 4 } else { 0 },
            ..Default::default()
        }
    }

    #[test]
    fn recency_weight_skips_the_exponential_only_where_it_would_not_matter() {
        let mut skipped = 0;
        for tau in [1e-4f32, 0.5, 30.0, 60.0, 3600.0] {
            for n in [1u32, 2, 3, 7, 30, 100, 1000, 65535] {
                let inv_n = 1.0 / n as f32;
                for i in 0..4000 {
                    // Ages from 0 through a few time constants, densest near inv_n.
                    let dt = (i as f32 / 4000.0).powi(3) * 4.0 * tau;
                    let full = (1.0 - (-dt / tau.max(1e-3)).exp()).max(inv_n);
                    let w = recency_weight(dt, tau, inv_n);
                    assert!(w.to_bits() == full.to_bits(), "tau {tau} n {n} dt {dt}: {w} vs {full}");
                    skipped += (dt / tau.max(1e-3) + 1e-6 < inv_n) as u32;
                }
            }
        }
        assert!(skipped > 10_000, "the shortcut was taken {skipped} times");
    }

    #[test]
    fn voxel_is_56_bytes() {
        assert!(std::mem::size_of::<Voxel>() == VOXEL_BYTES, "{}", std::mem::size_of::<Voxel>());
    }

    #[test]
    fn welford_matches_direct_mean_and_variance() {
        let xs = [300.0, 301.5, 299.25, 305.0, 300.75, 302.0];
        let mut v = Voxel::default();
        for (i, x) in xs.iter().enumerate() {
            v.update(&thermal_sample(*x, *x > 303.0), i as f32 * 0.1, &params(), 7);
        }
        let t = v.thermal();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / xs.len() as f64;
        assert_eq!(t.count, 6);
        assert!((t.mean_k as f64 - mean).abs() < 1e-3, "{} vs {mean}", t.mean_k);
        assert!((t.variance_k2 as f64 - var).abs() < 0.01 * var, "{} vs {var}", t.variance_k2);
        assert!((t.min_k - 299.25).abs() < 0.006 && (t.max_k - 305.0).abs() < 0.006);
        assert_eq!(t.hot_count, 1);
        assert_eq!(t.first_seen_s, 0.0);
        assert!((t.last_seen_s - 0.5).abs() < 1e-6);
    }

    #[test]
    fn recency_mean_follows_a_late_revisit() {
        let mut v = Voxel::default();
        for i in 0..20 {
            v.update(&thermal_sample(306.0, true), i as f32 * 0.1, &params(), 1);
        }
        // Five minutes later the hand print has cooled to ambient.
        v.update(&thermal_sample(296.0, false), 300.0, &params(), 1);
        let t = v.thermal();
        assert!((t.recent_mean_k - 296.0).abs() < 0.05, "{}", t.recent_mean_k);
        assert!(t.mean_k > 305.0);
    }

    #[test]
    fn colour_mean_stays_unbiased_with_many_hits() {
        let mut v = Voxel::default();
        for i in 0..2000u32 {
            let c = if i % 2 == 0 { 100.0 } else { 103.0 };
            let s = FrameSample { points: 3, offset_sum: [1.5; 3], rgb_sum: [3.0 * c; 3], ..Default::default() };
            v.update(&s, 0.0, &params(), 99);
        }
        let c = v.rgb()[0] as f32;
        assert!((c - 101.5).abs() <= 2.0, "{c}");
    }

    #[test]
    fn encode_decode_is_exact() {
        let mut v = Voxel::default();
        v.update(&thermal_sample(301.0, true), 1.0, &params(), 3);
        let s = FrameSample {
            points: 2,
            offset_sum: [0.2, 1.0, 1.8],
            normal_points: 2,
            normal_sum: [0.0, -2.0, 0.0],
            rgb_sum: [20.0, 40.0, 60.0],
            uv_points: 2,
            uv_sum: 300.0,
            uv_score_sum: 1.2,
            uv_score_max: 0.7,
            highlight_points: 2,
            ..Default::default()
        };
        v.update(&s, 2.0, &params(), 3);
        let mut b = Vec::new();
        v.encode(&mut b);
        assert_eq!(b.len(), VOXEL_BYTES);
        let arr: [u8; VOXEL_BYTES] = b.as_slice().try_into().unwrap();
        assert_eq!(Voxel::decode(&arr), v);
        assert_eq!(v.normal().unwrap(), [0.0, -1.0, 0.0]);
    }
}

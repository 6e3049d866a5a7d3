//! Colour ramps and the per-voxel colour modes shared by the PLY export and the renderer.

use serde::{Deserialize, Serialize};

use crate::map::VoxelMap;
use crate::query::heat::ambient_k;
use crate::query::QueryConfig;
use crate::voxel::Voxel;

/// How voxels are coloured in exports and pictures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ColorMode {
    /// The mean RGB colour.
    Rgb,
    /// Mean temperature on a warm ramp (black-purple-orange-yellow); unobserved voxels grey.
    Thermal,
    /// Mean UV score on a violet ramp; unobserved voxels grey.
    Uv,
    /// RGB, with heat traces in warm tones and contaminated voxels in magenta.
    #[default]
    RgbThermalUv,
}

impl ColorMode {
    /// Parses `rgb`, `thermal`, `uv` or `rgb-thermal-uv`.
    pub fn parse(s: &str) -> Option<ColorMode> {
        match s {
            "rgb" => Some(ColorMode::Rgb),
            "thermal" => Some(ColorMode::Thermal),
            "uv" => Some(ColorMode::Uv),
            "rgb-thermal-uv" => Some(ColorMode::RgbThermalUv),
            _ => None,
        }
    }
}

fn ramp(stops: &[(f32, [f32; 3])], t: f32) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    for w in stops.windows(2) {
        let (a, ca) = w[0];
        let (b, cb) = w[1];
        if t <= b {
            let f = if b > a { (t - a) / (b - a) } else { 0.0 };
            return [0, 1, 2].map(|k| ((ca[k] + f * (cb[k] - ca[k])) * 255.0).round() as u8);
        }
    }
    stops.last().map(|s| s.1.map(|c| (c * 255.0).round() as u8)).unwrap_or([0; 3])
}

/// A warm ramp for temperature, `t` in [0, 1] (inferno-like: black, purple, red, orange, yellow).
pub fn warm(t: f32) -> [u8; 3] {
    ramp(
        &[
            (0.0, [0.0, 0.0, 0.02]),
            (0.25, [0.34, 0.06, 0.43]),
            (0.5, [0.73, 0.21, 0.33]),
            (0.75, [0.98, 0.55, 0.04]),
            (1.0, [0.99, 1.0, 0.64]),
        ],
        t,
    )
}

/// A violet ramp for UV score, `t` in [0, 1].
pub fn violet(t: f32) -> [u8; 3] {
    ramp(&[(0.0, [0.05, 0.02, 0.12]), (0.5, [0.45, 0.15, 0.85]), (1.0, [1.0, 0.5, 1.0])], t)
}

/// Grey for voxels the relevant camera never saw.
pub const UNSEEN: [u8; 3] = [90, 90, 90];
/// Magenta for contaminated voxels in the combined mode.
pub const CONTAMINATED: [u8; 3] = [255, 0, 220];

/// The temperature range (kelvin) colours are scaled to: the 2nd percentile to the maximum of
/// the voxels' mean temperatures, at least 1 K wide; None without thermal observations.
pub fn temperature_range(map: &VoxelMap) -> Option<(f32, f32)> {
    let mut ts: Vec<f32> = map.voxels().map(|(_, v)| v.thermal()).filter(|t| t.count > 0).map(|t| t.mean_k).collect();
    if ts.is_empty() {
        return None;
    }
    ts.sort_unstable_by(f32::total_cmp);
    let at = |q: f32| ts[((ts.len() - 1) as f32 * q).round() as usize];
    // Low end robust to cold outliers; high end the warmest voxel, so heat traces are not clipped.
    let (lo, hi) = (at(0.02), at(1.0));
    Some(if hi - lo < 1.0 { (lo - 0.5, lo + 0.5) } else { (lo, hi) })
}

/// Colours voxels by a mode, with the scales fixed for one map.
#[derive(Debug, Clone)]
pub struct Colorizer {
    mode: ColorMode,
    range: Option<(f32, f32)>,
    hot_k: Option<f32>,
    query: QueryConfig,
}

impl Colorizer {
    /// A colorizer for `map` (computes the temperature range and the heat threshold once).
    pub fn new(map: &VoxelMap, mode: ColorMode, query: &QueryConfig) -> Self {
        let hot_k = ambient_k(map, query.min_observations).map(|a| a + query.delta_k);
        Colorizer { mode, range: temperature_range(map), hot_k, query: query.clone() }
    }

    /// The temperature range of the colour bar, kelvin.
    pub fn range(&self) -> Option<(f32, f32)> {
        self.range
    }

    /// Warm colour of a temperature on this map's scale.
    pub fn temperature_colour(&self, k: f32) -> [u8; 3] {
        match self.range {
            Some((lo, hi)) => warm((k - lo) / (hi - lo)),
            None => UNSEEN,
        }
    }

    /// The colour of one voxel.
    pub fn colour(&self, v: &Voxel) -> [u8; 3] {
        let t = v.thermal();
        let uv = v.uv();
        match self.mode {
            ColorMode::Rgb => v.rgb(),
            ColorMode::Thermal => {
                if t.count == 0 {
                    UNSEEN
                } else {
                    self.temperature_colour(t.mean_k)
                }
            }
            ColorMode::Uv => {
                if uv.count == 0 {
                    UNSEEN
                } else {
                    violet(uv.mean_score)
                }
            }
            ColorMode::RgbThermalUv => {
                let q = &self.query;
                if uv.count as u32 >= q.min_observations && uv.highlight_ratio() >= q.tau {
                    CONTAMINATED
                } else if let (Some(h), true) = (self.hot_k, t.count as u32 >= q.min_observations) {
                    if q.heat_statistic.of(&t) >= h {
                        self.temperature_colour(t.mean_k.max(h))
                    } else {
                        // Dim the RGB so traces stand out.
                        v.rgb().map(|c| (c as f32 * 0.7) as u8)
                    }
                } else {
                    v.rgb().map(|c| (c as f32 * 0.7) as u8)
                }
            }
        }
    }
}

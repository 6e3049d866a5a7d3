//! Colours of a fused cloud for display: the six modes of the paper. Hot areas are drawn in warm
//! tones (the red-to-yellow half of an inferno map, by temperature), UV traces in cool tones
//! (blue to purple, by UV score), everything else in its RGB colour (eq. 7).

use std::str::FromStr;

use crate::cloud::{flags, FusedCloud};

/// Colour of points a spectrum did not observe in the single-spectrum modes.
pub const NOT_OBSERVED: [u8; 3] = [48, 48, 48];

/// Percentiles of the observed values that span the colour map in `thermal` and `uv` modes.
const RANGE_PERCENTILES: (f64, f64) = (0.02, 0.98);

/// How a fused cloud is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ColourMode {
    /// The RGB camera's colours.
    Rgb,
    /// Temperature on an inferno map over the frame's range (grey where not observed).
    Thermal,
    /// UV score on a black-blue-purple map over the frame's range (grey where not observed).
    Uv,
    /// RGB, with hot points in warm tones.
    RgbThermal,
    /// RGB, with UV traces in cool tones.
    RgbUv,
    /// RGB, with hot points warm and UV traces cool (points that are both get the mean of the two).
    RgbThermalUv,
}

impl ColourMode {
    /// Every mode, in the order of [`Self::NAMES`].
    pub const ALL: [ColourMode; 6] = [Self::Rgb, Self::Thermal, Self::Uv, Self::RgbThermal, Self::RgbUv, Self::RgbThermalUv];
    /// The mode names accepted on the command line.
    pub const NAMES: [&'static str; 6] = ["rgb", "thermal", "uv", "rgb-thermal", "rgb-uv", "rgb-thermal-uv"];

    /// The mode's name (`rgb-thermal-uv`, ...).
    pub fn name(self) -> &'static str {
        Self::NAMES[Self::ALL.iter().position(|m| *m == self).unwrap_or(0)]
    }
}

impl std::fmt::Display for ColourMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ColourMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::NAMES
            .iter()
            .position(|n| *n == s)
            .map(|i| Self::ALL[i])
            .ok_or_else(|| format!("unknown colour mode `{s}` (expected one of: {})", Self::NAMES.join(", ")))
    }
}

/// Inferno colour map anchors (t = 0, 1/8, ..., 1).
const INFERNO: [[u8; 3]; 9] = [
    [0, 0, 4],
    [40, 11, 84],
    [101, 21, 110],
    [159, 42, 99],
    [212, 72, 66],
    [245, 125, 21],
    [250, 193, 39],
    [245, 240, 110],
    [252, 255, 164],
];

/// UV map anchors: black, deep blue, blue, purple, pale lavender.
const UV_MAP: [[u8; 3]; 5] = [[0, 0, 0], [20, 30, 140], [50, 70, 255], [150, 50, 255], [225, 190, 255]];

/// Blue-to-purple highlight tones for UV traces.
const UV_HIGHLIGHT_MAP: [[u8; 3]; 2] = [[40, 90, 255], [180, 40, 255]];

fn lerp_map(map: &[[u8; 3]], t: f32) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (map.len() - 1) as f32;
    let i = (x as usize).min(map.len() - 2);
    let a = x - i as f32;
    let mut out = [0u8; 3];
    for c in 0..3 {
        out[c] = (map[i][c] as f32 + a * (map[i + 1][c] as f32 - map[i][c] as f32)).round() as u8;
    }
    out
}

/// Inferno colour of `t` in [0, 1].
pub fn inferno(t: f32) -> [u8; 3] {
    lerp_map(&INFERNO, t)
}

/// Warm highlight colour of `t` in [0, 1]: red through orange to yellow (inferno 0.5-0.875).
pub fn warm(t: f32) -> [u8; 3] {
    inferno(0.5 + 0.375 * t.clamp(0.0, 1.0))
}

/// Cool highlight colour of `t` in [0, 1]: blue to purple.
pub fn cool(t: f32) -> [u8; 3] {
    lerp_map(&UV_HIGHLIGHT_MAP, t)
}

/// The colour of every entry of `cloud` (row-major, including entries without depth) in `mode`.
pub fn colourise(cloud: &FusedCloud, mode: ColourMode) -> Vec<[u8; 3]> {
    let mut out = Vec::new();
    colourise_into(cloud, mode, &mut out);
    out
}

/// As [`colourise`], into a reused buffer.
pub fn colourise_into(cloud: &FusedCloud, mode: ColourMode, out: &mut Vec<[u8; 3]>) {
    out.clear();
    out.extend_from_slice(&cloud.rgb);
    let n = cloud.len().min(out.len());
    let normalise = |v: f32, (lo, hi): (f32, f32)| if hi > lo { (v - lo) / (hi - lo) } else { 1.0 };
    match mode {
        ColourMode::Rgb => {}
        ColourMode::Thermal | ColourMode::Uv => {
            let (bit, values, map): (u8, &[f32], &[[u8; 3]]) = if mode == ColourMode::Thermal {
                (flags::SEEN_THERMAL, &cloud.temperature, &INFERNO)
            } else {
                (flags::SEEN_UV, &cloud.uv_score, &UV_MAP)
            };
            let range = percentile_range(values, &cloud.flags, bit, RANGE_PERCENTILES);
            for i in 0..n {
                out[i] = if cloud.flags[i] & bit != 0 && values[i].is_finite() {
                    lerp_map(map, normalise(values[i], range))
                } else {
                    NOT_OBSERVED
                };
            }
        }
        ColourMode::RgbThermal | ColourMode::RgbUv | ColourMode::RgbThermalUv => {
            let thermal = mode != ColourMode::RgbUv;
            let uv = mode != ColourMode::RgbThermal;
            let hot_range = min_max(&cloud.temperature, &cloud.flags, flags::HOT);
            let uv_range = min_max(&cloud.uv_score, &cloud.flags, flags::UV_HIGHLIGHT);
            for i in 0..n {
                let f = cloud.flags[i];
                let hot = (thermal && f & flags::HOT != 0).then(|| warm(normalise(cloud.temperature[i], hot_range)));
                let trace = (uv && f & flags::UV_HIGHLIGHT != 0).then(|| cool(normalise(cloud.uv_score[i], uv_range)));
                out[i] = match (hot, trace) {
                    (Some(a), Some(b)) => [0, 1, 2].map(|c| ((a[c] as u16 + b[c] as u16) / 2) as u8),
                    (Some(a), None) | (None, Some(a)) => a,
                    (None, None) => out[i],
                };
            }
        }
    }
}

/// Min and max of the finite values whose flags have `bit`.
fn min_max(values: &[f32], fl: &[u8], bit: u8) -> (f32, f32) {
    values
        .iter()
        .zip(fl)
        .filter(|(v, f)| **f & bit != 0 && v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (v, _)| (lo.min(*v), hi.max(*v)))
}

/// The `lo` and `hi` percentiles of the finite values whose flags have `bit`.
fn percentile_range(values: &[f32], fl: &[u8], bit: u8, (lo, hi): (f64, f64)) -> (f32, f32) {
    let mut v: Vec<f32> = values.iter().zip(fl).filter(|(v, f)| **f & bit != 0 && v.is_finite()).map(|(v, _)| *v).collect();
    if v.is_empty() {
        return (0.0, 1.0);
    }
    v.sort_unstable_by(f32::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (at(lo), at(hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_exactly() {
        for (m, n) in ColourMode::ALL.iter().zip(ColourMode::NAMES) {
            assert_eq!(n.parse::<ColourMode>(), Ok(*m));
            assert_eq!(m.to_string(), n);
        }
        let e = "rgb+uv".parse::<ColourMode>().unwrap_err();
        assert!(e.contains("rgb-thermal-uv"), "{e}");
    }

    #[test]
    fn hot_is_warm_uv_is_cool_rest_is_rgb() {
        let mut c = FusedCloud::new(3, 1);
        c.rgb = vec![[10, 20, 30]; 3];
        c.flags = vec![
            flags::VALID_DEPTH | flags::SEEN_THERMAL | flags::HOT,
            flags::VALID_DEPTH | flags::SEEN_UV | flags::UV_HIGHLIGHT,
            flags::VALID_DEPTH,
        ];
        c.temperature = vec![310.0, 295.0, 295.0];
        c.uv_score = vec![0.0, 9.0, 0.0];
        let out = colourise(&c, ColourMode::RgbThermalUv);
        let [r, g, b] = out[0];
        assert!(r > 200 && r as u16 >= g as u16 && b < 120, "warm {:?}", out[0]);
        let [r, _, b] = out[1];
        assert!(b > 200 && b > r, "cool {:?}", out[1]);
        assert_eq!(out[2], [10, 20, 30]);
        assert_eq!(colourise(&c, ColourMode::RgbThermal)[1], [10, 20, 30]);
        assert_eq!(colourise(&c, ColourMode::Thermal)[1], NOT_OBSERVED);
        assert_eq!(colourise(&c, ColourMode::Rgb), c.rgb);
    }
}

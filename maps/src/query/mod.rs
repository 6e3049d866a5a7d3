//! Questions a user asks of a map.
//!
//! - [`contaminated`]: UV-highlighted regions (highlight ratio >= tau, enough observations).
//! - [`heat`]: heat traces (warmer than the robust ambient by delta kelvin).
//! - [`coverage`]: what the thermal and UV cameras observed, and where the scan is blind.
//! - [`spatial`]: voxels and regions in a box or sphere, the voxel a ray hits, the nearest region.
//!
//! Every region query clusters its voxels along the surface ([`cluster`]) and measures area
//! from the surface the voxels cover ([`area`]).

pub mod area;
pub(crate) mod blockmask;
pub mod cluster;
pub mod contaminated;
pub mod coverage;
pub mod heat;
pub mod region;
pub mod spatial;
#[cfg(test)]
pub(crate) mod test_maps;

use serde::{Deserialize, Serialize};

pub use contaminated::contaminated;
pub use coverage::{coverage, Coverage};
pub use heat::{heat, HeatStatistic};
pub use region::{Region, RegionKind, Surface};

use crate::error::{MapError, Result};

/// Settings of the queries: the `[query]` section of `spectramap.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QueryConfig {
    /// A voxel is contaminated when highlighted frames / observed frames >= tau. Default 0.5.
    pub tau: f32,
    /// Frames a voxel must have been observed in (by the UV camera for contamination, the thermal camera for heat). Default 3.
    pub min_observations: u32,
    /// Regions smaller than this are dropped, m^2. Default 0.0004 (4 cm^2).
    pub min_area_m2: f64,
    /// A heat trace is at least this much warmer than ambient, kelvin. Default 2.0.
    pub delta_k: f32,
    /// Which voxel temperature the heat test uses. Default `mean`.
    pub heat_statistic: HeatStatistic,
    /// Neighbouring voxels join one region when their normals differ by at most this, degrees. Default 45.
    pub max_normal_angle_deg: f32,
    /// A region's area is that of its voxels at or above this fraction of the region's own rise
    /// (its 95th-percentile temperature above ambient for heat, its 95th-percentile UV score above
    /// the background's 0 for UV): the cameras' blur widens the detection contour by about a
    /// pixel, and the partial-level contour undoes that. 0 measures every detected voxel. Default 0.4.
    pub area_level: f32,
    /// Detected voxels up to this far apart along one surface join one region, metres (rounded
    /// to voxels, at most 7): a thin cooler or unlit gap, such as the crease between a hand
    /// print's palm and its fingers, does not split a region. 0 joins touching voxels only. Default 0.02.
    pub join_gap_m: f32,
}

impl Default for QueryConfig {
    fn default() -> Self {
        QueryConfig {
            tau: 0.5,
            min_observations: 3,
            min_area_m2: 0.0004,
            delta_k: 2.0,
            heat_statistic: HeatStatistic::Mean,
            max_normal_angle_deg: 45.0,
            area_level: 0.4,
            join_gap_m: 0.02,
        }
    }
}

impl QueryConfig {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: String| Err(MapError::BadConfig { field: format!("query.{field}"), reason });
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", format!("{} is not in (0, 1]", self.tau));
        }
        if !(self.min_area_m2 >= 0.0 && self.min_area_m2.is_finite()) {
            return bad("min_area_m2", format!("{} must be >= 0", self.min_area_m2));
        }
        if !(self.delta_k.is_finite()) {
            return bad("delta_k", format!("{} is not finite", self.delta_k));
        }
        if !(self.max_normal_angle_deg >= 0.0 && self.max_normal_angle_deg <= 180.0) {
            return bad("max_normal_angle_deg", format!("{} is not in [0, 180]", self.max_normal_angle_deg));
        }
        if !(self.area_level >= 0.0 && self.area_level < 1.0) {
            return bad("area_level", format!("{} is not in [0, 1)", self.area_level));
        }
        if !(self.join_gap_m >= 0.0 && self.join_gap_m.is_finite()) {
            return bad("join_gap_m", format!("{} must be >= 0 metres", self.join_gap_m));
        }
        Ok(())
    }

    /// The bridged gap in voxels of `voxel_size_m` ([`QueryConfig::join_gap_m`] rounded, at most [`cluster::MAX_GAP_VOXELS`]).
    pub fn gap_voxels(&self, voxel_size_m: f32) -> u32 {
        let g = (self.join_gap_m / voxel_size_m).round();
        if g >= 1.0 {
            (g as u32).min(cluster::MAX_GAP_VOXELS)
        } else {
            0
        }
    }

    /// Cosine of the normal-agreement angle.
    pub fn min_normal_dot(&self) -> f32 {
        self.max_normal_angle_deg.to_radians().cos()
    }
}

/// Drops regions under `min_area`, sorts the rest by decreasing area and numbers them from 1.
pub(crate) fn finish(mut regions: Vec<Region>, min_area: f64) -> Vec<Region> {
    regions.retain(|r| r.area_m2 >= min_area);
    regions.sort_by(|a, b| b.area_m2.total_cmp(&a.area_m2).then(a.bbox_min[0].total_cmp(&b.bbox_min[0])));
    for (i, r) in regions.iter_mut().enumerate() {
        r.id = i as u32 + 1;
    }
    regions
}

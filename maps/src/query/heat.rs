//! Heat traces: voxels whose temperature exceeds the map's robust ambient estimate (the median
//! of the voxels' mean temperatures) by delta kelvin, clustered along the surface.

use serde::{Deserialize, Serialize};

use crate::block::VoxelIndex;
use crate::lookup::VoxelLookup;
use crate::map::VoxelMap;
use crate::query::region::{contour_area, geometry, median_u32, wilson_lower, Region, RegionKind};
use crate::query::{cluster::clusters, finish, QueryConfig};
use crate::voxel::ThermalStats;

/// Which per-voxel temperature the heat test compares with ambient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeatStatistic {
    /// The mean over all frames that saw the voxel.
    #[default]
    Mean,
    /// The recency-weighted mean (what the voxel is like now; cooled prints fade).
    Recent,
    /// The highest frame temperature (any time it was warm; noisier).
    Max,
}

impl HeatStatistic {
    /// The statistic's value for one voxel, kelvin.
    pub fn of(self, t: &ThermalStats) -> f32 {
        match self {
            HeatStatistic::Mean => t.mean_k,
            HeatStatistic::Recent => t.recent_mean_k,
            HeatStatistic::Max => t.max_k,
        }
    }
}

/// The map's robust ambient temperature, kelvin: the median mean temperature of voxels seen by
/// the thermal camera in at least `min_observations` frames (None if there are none).
pub fn ambient_k(map: &VoxelMap, min_observations: u32) -> Option<f32> {
    use rayon::prelude::*;
    let min = min_observations.max(1);
    // The median does not depend on the order the temperatures are gathered in, so blocks are
    // scanned in parallel, reading only the two fields needed; then one selection (no sort).
    let mut ts: Vec<f32> = map
        .blocks
        .par_iter()
        .with_min_len(256)
        .fold(Vec::new, |mut out, b| {
            out.extend(b.voxels.iter().filter(|v| v.t_count as u32 >= min).map(|v| v.t_mean_k));
            out
        })
        .reduce(Vec::new, |mut a, mut b| {
            if a.len() < b.len() {
                std::mem::swap(&mut a, &mut b);
            }
            a.append(&mut b);
            a
        });
    if ts.is_empty() {
        return None;
    }
    let mid = ts.len() / 2;
    Some(*ts.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// Voxels warmer than `ambient + delta` by the configured statistic.
pub fn hot_voxels(map: &VoxelMap, cfg: &QueryConfig, ambient: f32) -> Vec<VoxelIndex> {
    let limit = ambient + cfg.delta_k;
    let min = cfg.min_observations;
    match cfg.heat_statistic {
        // The common case reads the two stored fields instead of decoding every statistic.
        HeatStatistic::Mean => map.select(|v| v.t_count as u32 >= min && v.t_mean_k >= limit),
        stat => map.select(|v| {
            let t = v.thermal();
            t.count as u32 >= min && stat.of(&t) >= limit
        }),
    }
}

/// Heat-trace regions of at least `cfg.min_area_m2`, largest first, ids from 1.
pub fn heat(map: &VoxelMap, cfg: &QueryConfig) -> Vec<Region> {
    let Some(ambient) = ambient_k(map, cfg.min_observations) else { return Vec::new() };
    let selected = hot_voxels(map, cfg, ambient);
    let regions = clusters(map, &selected, cfg.min_normal_dot(), cfg.gap_voxels(map.voxel_size()))
        .into_iter()
        .map(|vs| {
            let mut r = geometry(map, RegionKind::Heat, vs);
            let (mut peak, mut sum, mut conf) = (f32::NEG_INFINITY, 0f64, 0f64);
            let (mut first, mut last) = (f32::INFINITY, f32::NEG_INFINITY);
            let mut counts = Vec::with_capacity(r.voxels.len());
            let mut lookup = VoxelLookup::new(map);
            for v in r.voxels.iter().filter_map(|i| lookup.get(*i)) {
                let t = v.thermal();
                peak = peak.max(t.max_k);
                sum += t.mean_k as f64;
                conf += wilson_lower(t.hot_count as u32, t.count as u32) as f64;
                first = first.min(t.first_seen_s);
                last = last.max(t.last_seen_s);
                counts.push(t.count as u32);
            }
            let n = counts.len().max(1) as f64;
            // The area at the partial-level contour of the region's own rise (the thermal
            // camera's blur widens the delta contour by about a thermal pixel).
            r.area_m2 = contour_area(map, &r.voxels, |v| cfg.heat_statistic.of(&v.thermal()), ambient, cfg.area_level);
            r.peak_temperature_k = Some(peak);
            r.mean_temperature_k = Some((sum / n) as f32);
            r.ambient_k = Some(ambient);
            r.confidence = (conf / n) as f32;
            r.first_seen_s = first;
            r.last_seen_s = last;
            r.observations = median_u32(&mut counts);
            r
        })
        .collect();
    finish(regions, cfg.min_area_m2)
}

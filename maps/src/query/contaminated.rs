//! Contaminated regions: voxels whose UV highlight ratio (highlighted frames / observed frames)
//! reaches tau with at least the minimum number of observations, clustered along the surface.

use crate::block::VoxelIndex;
use crate::lookup::VoxelLookup;
use crate::map::VoxelMap;
use crate::query::region::{contour_area, geometry, median_u32, wilson_lower, Region, RegionKind};
use crate::query::{cluster::clusters, finish, QueryConfig};

/// Voxels that pass the contamination test.
pub fn contaminated_voxels(map: &VoxelMap, cfg: &QueryConfig) -> Vec<VoxelIndex> {
    map.select(|v| {
        let uv = v.uv();
        uv.count as u32 >= cfg.min_observations && uv.highlight_ratio() >= cfg.tau
    })
}

/// UV-contaminated regions of at least `cfg.min_area_m2`, largest first, ids from 1.
pub fn contaminated(map: &VoxelMap, cfg: &QueryConfig) -> Vec<Region> {
    let selected = contaminated_voxels(map, cfg);
    let regions = clusters(map, &selected, cfg.min_normal_dot(), cfg.gap_voxels(map.voxel_size()))
        .into_iter()
        .map(|vs| {
            let mut r = geometry(map, RegionKind::Uv, vs);
            let (mut sum_score, mut max_score, mut conf) = (0f64, f32::NEG_INFINITY, 0f64);
            let (mut first, mut last) = (f32::INFINITY, f32::NEG_INFINITY);
            let mut counts = Vec::with_capacity(r.voxels.len());
            let mut lookup = VoxelLookup::new(map);
            for v in r.voxels.iter().filter_map(|i| lookup.get(*i)) {
                let uv = v.uv();
                sum_score += uv.mean_score as f64;
                max_score = max_score.max(uv.max_score);
                conf += wilson_lower(uv.highlighted as u32, uv.count as u32) as f64;
                first = first.min(uv.first_seen_s);
                last = last.max(uv.last_seen_s);
                counts.push(uv.count as u32);
            }
            let n = counts.len().max(1) as f64;
            // The area at the partial-level contour of the region's UV score above the
            // background's 0 (the UV denoising and the optics blur the highlight's edge).
            r.area_m2 = contour_area(map, &r.voxels, |v| v.uv().mean_score, 0.0, cfg.area_level);
            r.mean_uv_score = Some((sum_score / n) as f32);
            r.max_uv_score = Some(max_score);
            r.confidence = (conf / n) as f32;
            r.first_seen_s = first;
            r.last_seen_s = last;
            r.observations = median_u32(&mut counts);
            r
        })
        .collect();
    finish(regions, cfg.min_area_m2)
}

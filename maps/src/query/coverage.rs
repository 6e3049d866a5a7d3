//! Coverage: how much of the mapped surface the thermal and the UV camera observed, and the
//! unobserved patches as regions, so an inspector knows where the scan is blind rather than clean.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::block::{voxel_of, BlockIndex, MaskIter, VoxelIndex};
use crate::map::VoxelMap;
use crate::query::area::{max_surface_area, BlockTotals};
use crate::query::blockmask::{self, Mask};
use crate::query::region::{geometry_visiting, Region, RegionKind};
use crate::query::{cluster::clusters_of_blocks, finish, QueryConfig};

/// The coverage answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// Area of all mapped surface, m^2.
    pub surface_m2: f64,
    /// Area the thermal camera observed at least once, m^2.
    pub thermal_observed_m2: f64,
    /// `thermal_observed_m2` as a percentage of `surface_m2`.
    pub thermal_percent: f64,
    /// Area the UV camera observed at least once, m^2.
    pub uv_observed_m2: f64,
    /// `uv_observed_m2` as a percentage of `surface_m2`.
    pub uv_percent: f64,
    /// Unobserved patches of at least `min_area_m2` (kind `unobserved`), largest first.
    pub regions: Vec<Region>,
}

/// Coverage of the thermal and UV cameras over the mapped surface.
pub fn coverage(map: &VoxelMap, cfg: &QueryConfig) -> Coverage {
    let min_dot = cfg.min_normal_dot();
    // One pass over the voxels (parallel over blocks) counts the surface totals' crossings and
    // marks what each camera saw (subset 0: seen by the thermal camera, subset 1: by the UV
    // camera); the blind voxels are read from those marks. Then the totals' sums run beside the
    // clustering and the regions' geometry, so that either side's sequential parts overlap the
    // other side's work.
    let totals = BlockTotals::count(map, |v| (v.t_count > 0) as u8 | ((v.uv_count > 0) as u8) << 1);
    let ((surface, seen), regions) = rayon::join(
        || totals.areas(map),
        || {
            let (blind, blind_blocks) = blind_voxels(map, &totals);
            // A cluster too small to reach the minimum area whatever its normals is not listed.
            let mut min_voxels = 1;
            while min_voxels < blind.len() && max_surface_area(min_voxels, map.voxel_size()) < cfg.min_area_m2 {
                min_voxels += 1;
            }
            let clustered = clusters_of_blocks(map, &blind, &blind_blocks, min_dot, 0, min_voxels);
            unobserved_regions(map, clustered, cfg.min_area_m2)
        },
    );
    let t = seen[0].min(surface);
    let u = seen[1].min(surface);
    let pct = |a: f64| if surface > 0.0 { 100.0 * a / surface } else { 0.0 };
    Coverage {
        surface_m2: surface,
        thermal_observed_m2: t,
        thermal_percent: pct(t),
        uv_observed_m2: u,
        uv_percent: pct(u),
        regions: finish(regions, cfg.min_area_m2),
    }
}

/// The voxels some camera never saw (t_count or uv_count 0), in block order as
/// [`VoxelMap::select`] gives them, and the same as the masks of the blocks that hold any,
/// from the marks of `totals` (in parallel over blocks).
fn blind_voxels(map: &VoxelMap, totals: &BlockTotals) -> (Vec<VoxelIndex>, Vec<(BlockIndex, Mask)>) {
    type Blind = (Vec<VoxelIndex>, Vec<(BlockIndex, Mask)>);
    map.keys
        .par_iter()
        .zip(map.blocks.par_iter())
        .enumerate()
        .with_min_len(64)
        .fold(Blind::default, |(mut voxels, mut blocks), (slot, (key, block))| {
            let seen_by_both = blockmask::and(totals.subset(slot, 0), totals.subset(slot, 1));
            let blind = blockmask::and_not(&block.mask, &seen_by_both);
            if !blockmask::is_empty(&blind) {
                voxels.extend(MaskIter::new(blind).map(|l| voxel_of(*key, l)));
                blocks.push((*key, blind));
            }
            (voxels, blocks)
        })
        .reduce(Blind::default, |(mut a, mut ab), (mut b, mut bb)| {
            a.append(&mut b);
            ab.append(&mut bb);
            (a, ab)
        })
}

/// The unobserved regions of the blind voxels' clusters, each with its geometry and the camera
/// that never saw it. Each region's geometry is independent of the others': in parallel over
/// regions, in the clusters' order (so `finish` numbers them as before). A cluster too small to
/// reach `min_area_m2` whatever its normals (most of a noisy map's clusters are one or two
/// voxels) would be dropped by `finish`: its geometry is not computed.
fn unobserved_regions(map: &VoxelMap, clustered: Vec<Vec<VoxelIndex>>, min_area_m2: f64) -> Vec<Region> {
    clustered
        .into_par_iter()
        .filter(|vs| max_surface_area(vs.len(), map.voxel_size()) >= min_area_m2)
        .map(|vs| {
            let (mut no_t, mut no_u) = (false, false);
            let mut r = geometry_visiting(map, RegionKind::Unobserved, vs, |v| {
                no_t |= v.t_count == 0;
                no_u |= v.uv_count == 0;
            });
            r.confidence = 1.0;
            r.blind_to = Some(
                match (no_t, no_u) {
                    (true, true) => "thermal+uv",
                    (true, false) => "thermal",
                    _ => "uv",
                }
                .to_string(),
            );
            r
        })
        .collect()
}

//! A region: a surface-connected cluster of voxels with what a report says about it.

use serde::{Deserialize, Serialize};

use crate::block::VoxelIndex;
use crate::lookup::VoxelLookup;
use crate::map::VoxelMap;
use crate::query::area::{surface_area, surface_area_visiting};
use crate::voxel::Voxel;

/// What a region is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegionKind {
    /// UV-fluorescent contamination.
    Uv,
    /// A heat trace (warmer than ambient).
    Heat,
    /// Mapped surface the thermal or the UV camera never observed.
    Unobserved,
}

impl RegionKind {
    /// The kind's name in reports (`uv`, `heat`, `unobserved`).
    pub fn name(self) -> &'static str {
        match self {
            RegionKind::Uv => "uv",
            RegionKind::Heat => "heat",
            RegionKind::Unobserved => "unobserved",
        }
    }
}

/// The surface a region lies on, from its mean normal and the map's up direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Surface {
    /// Horizontal, facing up (floor, table top): normal within 30 degrees of up.
    Floor,
    /// Vertical: normal within 30 degrees of horizontal.
    Wall,
    /// Anything else (ceilings, slopes, unknown orientation).
    Other,
}

impl Surface {
    /// Classifies a unit normal against the unit `up` direction.
    pub fn classify(normal: Option<[f32; 3]>, up: [f32; 3]) -> Surface {
        let Some(n) = normal else { return Surface::Other };
        let d = n[0] * up[0] + n[1] * up[1] + n[2] * up[2];
        if d >= 30f32.to_radians().cos() {
            Surface::Floor
        } else if d.abs() <= 30f32.to_radians().sin() {
            Surface::Wall
        } else {
            Surface::Other
        }
    }

    /// The surface's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Surface::Floor => "floor",
            Surface::Wall => "wall",
            Surface::Other => "other",
        }
    }
}

/// One region of a query's answer. Coordinates are metres in the map's world frame; times are
/// seconds since the map's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// Region id, 1-based, in decreasing order of area within its kind.
    pub id: u32,
    /// What the region is.
    pub kind: RegionKind,
    /// Mean of the voxel centroids, metres.
    pub centroid: [f32; 3],
    /// Surface area, m^2 (see [`crate::query::area`]).
    pub area_m2: f64,
    /// Minimum corner of the voxels' bounding box, metres.
    pub bbox_min: [f32; 3],
    /// Maximum corner of the voxels' bounding box, metres.
    pub bbox_max: [f32; 3],
    /// Number of voxels.
    pub voxel_count: usize,
    /// The surface it lies on.
    pub surface: Surface,
    /// Mean unit normal (world frame), if known.
    pub normal: Option<[f32; 3]>,
    /// Median over the voxels of the frames in which the relevant camera (UV for `uv`, thermal for `heat`) observed them.
    pub observations: u32,
    /// Confidence in [0, 1]: mean over voxels of the 95 % Wilson lower bound of their highlighted (uv) or hot (heat) frame ratio; for `unobserved`, 1.
    pub confidence: f32,
    /// Earliest observation by the relevant camera, seconds since the map's start.
    pub first_seen_s: f32,
    /// Latest observation by the relevant camera, seconds since the map's start.
    pub last_seen_s: f32,
    /// Mean UV score over the voxels (uv regions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_uv_score: Option<f32>,
    /// Largest UV score (uv regions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub max_uv_score: Option<f32>,
    /// Highest frame temperature of any voxel, kelvin (heat regions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub peak_temperature_k: Option<f32>,
    /// Mean temperature over the voxels, kelvin (heat regions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_temperature_k: Option<f32>,
    /// The map's robust ambient temperature the region was compared with, kelvin (heat regions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ambient_k: Option<f32>,
    /// Which camera never saw it: `thermal`, `uv` or `thermal+uv` (unobserved regions).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub blind_to: Option<String>,
    /// The region's voxels (not serialised).
    #[serde(skip)]
    pub voxels: Vec<VoxelIndex>,
}

/// Wilson score lower bound (z = 1.96) of `k` successes in `n` trials.
pub fn wilson_lower(k: u32, n: u32) -> f32 {
    if n == 0 {
        return 0.0;
    }
    let (k, n, z) = (k as f64, n as f64, 1.96f64);
    let p = k / n;
    let den = 1.0 + z * z / n;
    let centre = p + z * z / (2.0 * n);
    let spread = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((centre - spread) / den).max(0.0) as f32
}

/// The geometric part of a region from its voxels (kind-specific fields left empty).
pub fn geometry(map: &VoxelMap, kind: RegionKind, voxels: Vec<VoxelIndex>) -> Region {
    geometry_visiting(map, kind, voxels, |_| {})
}

/// [`geometry`], calling `visit` with each of the region's voxels that is in the map on the
/// way (one pass over the voxels for both).
pub(crate) fn geometry_visiting(map: &VoxelMap, kind: RegionKind, voxels: Vec<VoxelIndex>, mut visit: impl FnMut(&Voxel)) -> Region {
    let s = map.voxel_size();
    let mut c = [0f64; 3];
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for v in &voxels {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let n = voxels.len().max(1) as f64;
    let (area, normal) = surface_area_visiting(map, &voxels, |v, x| {
        let p = map.centroid(v, x);
        for k in 0..3 {
            c[k] += p[k] as f64;
        }
        visit(x);
    });
    Region {
        id: 0,
        kind,
        centroid: c.map(|x| (x / n) as f32),
        area_m2: area,
        bbox_min: lo.map(|x| x as f32 * s),
        bbox_max: hi.map(|x| (x + 1) as f32 * s),
        voxel_count: voxels.len(),
        surface: Surface::classify(normal, map.meta().up),
        normal,
        observations: 0,
        confidence: 0.0,
        first_seen_s: 0.0,
        last_seen_s: 0.0,
        mean_uv_score: None,
        max_uv_score: None,
        peak_temperature_k: None,
        mean_temperature_k: None,
        ambient_k: None,
        blind_to: None,
        voxels,
    }
}

/// Quantile of the region values whose level sets the area contour (robust to a hot pixel).
pub const CONTOUR_PEAK_QUANTILE: f64 = 0.95;

/// Area in m^2 of the region's voxels whose `value` reaches `base + level * (peak - base)`, peak
/// being the [`CONTOUR_PEAK_QUANTILE`] of `value` over the region (all voxels when `level` is 0,
/// or when no voxel has a finite value).
pub fn contour_area(map: &VoxelMap, voxels: &[VoxelIndex], value: impl Fn(&Voxel) -> f32, base: f32, level: f32) -> f64 {
    let mut lookup = VoxelLookup::new(map);
    let values: Vec<f32> = voxels.iter().map(|v| lookup.get(*v).map_or(f32::NAN, &value)).collect();
    let mut finite: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if level <= 0.0 || finite.is_empty() {
        return surface_area(map, voxels).0;
    }
    let k = ((finite.len() - 1) as f64 * CONTOUR_PEAK_QUANTILE).round() as usize;
    let peak = *finite.select_nth_unstable_by(k, f32::total_cmp).1;
    let limit = base + level * (peak - base);
    let core: Vec<VoxelIndex> = voxels.iter().zip(&values).filter(|(_, x)| **x >= limit).map(|(v, _)| *v).collect();
    surface_area(map, &core).0
}

/// Median of `xs` (0 when empty); reorders `xs`.
pub fn median_u32(xs: &mut [u32]) -> u32 {
    if xs.is_empty() {
        return 0;
    }
    let mid = xs.len() / 2;
    *xs.select_nth_unstable(mid).1
}

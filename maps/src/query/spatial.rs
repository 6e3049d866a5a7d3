//! Spatial questions: voxels and regions inside a box or a sphere (parry3d shapes), the voxel a
//! ray hits first ("what is the rig pointing at"), and the region nearest a point (kiddo).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::Ball;

use crate::block::{voxel_of, VoxelIndex, BLOCK_EDGE};
use crate::map::VoxelMap;
use crate::query::region::Region;

fn v3(p: [f32; 3]) -> Vector {
    Vector::new(p[0], p[1], p[2])
}

fn block_aabb(map: &VoxelMap, b: [i32; 3]) -> Aabb {
    let e = map.voxel_size() * BLOCK_EDGE as f32;
    let lo = v3(b.map(|c| c as f32 * e));
    Aabb::new(lo, lo + Vector::splat(e))
}

/// Voxels whose centroid lies inside the box `[mins, maxs]` (metres, world frame).
pub fn voxels_in_box(map: &VoxelMap, mins: [f32; 3], maxs: [f32; 3]) -> Vec<VoxelIndex> {
    let q = Aabb::new(v3(mins), v3(maxs));
    let mut out = Vec::new();
    for (k, b) in map.blocks() {
        if !block_aabb(map, k).intersects(&q) {
            continue;
        }
        for (l, v) in b.iter() {
            let i = voxel_of(k, l);
            if q.contains_local_point(v3(map.centroid(i, v))) {
                out.push(i);
            }
        }
    }
    out
}

/// Voxels whose centroid lies inside the sphere (metres, world frame).
pub fn voxels_in_sphere(map: &VoxelMap, center: [f32; 3], radius: f32) -> Vec<VoxelIndex> {
    let ball = Ball::new(radius.max(0.0));
    let pose = Pose::from_translation(v3(center));
    let q = Aabb::new(v3(center) - Vector::splat(radius), v3(center) + Vector::splat(radius));
    let mut out = Vec::new();
    for (k, b) in map.blocks() {
        if !block_aabb(map, k).intersects(&q) {
            continue;
        }
        for (l, v) in b.iter() {
            let i = voxel_of(k, l);
            if ball.contains_point(&pose, v3(map.centroid(i, v))) {
                out.push(i);
            }
        }
    }
    out
}

fn region_aabb(r: &Region) -> Aabb {
    Aabb::new(v3(r.bbox_min), v3(r.bbox_max))
}

/// Regions whose bounding box intersects the box `[mins, maxs]`.
pub fn regions_in_box<'a>(regions: &'a [Region], mins: [f32; 3], maxs: [f32; 3]) -> Vec<&'a Region> {
    let q = Aabb::new(v3(mins), v3(maxs));
    regions.iter().filter(|r| region_aabb(r).intersects(&q)).collect()
}

/// Regions whose bounding box intersects the sphere.
pub fn regions_in_sphere<'a>(regions: &'a [Region], center: [f32; 3], radius: f32) -> Vec<&'a Region> {
    regions.iter().filter(|r| region_aabb(r).distance_to_local_point(v3(center), true) <= radius).collect()
}

/// The first occupied voxel along a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// The voxel hit.
    pub voxel: VoxelIndex,
    /// Distance from the ray origin to where the ray enters the voxel, metres.
    pub distance_m: f32,
    /// The entry point, metres (world frame).
    pub point: [f32; 3],
}

/// The first occupied voxel a ray from `origin` along `direction` (any length, world frame)
/// meets within `max_distance_m`. The ray is clipped to the map's bounds with parry3d's ray
/// cast, then walks the voxel grid (Amanatides-Woo traversal).
pub fn raycast(map: &VoxelMap, origin: [f32; 3], direction: [f32; 3], max_distance_m: f32) -> Option<RayHit> {
    let len = (direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2]).sqrt();
    if !(len > 0.0) || !origin.iter().all(|c| c.is_finite()) {
        return None;
    }
    let d = direction.map(|c| c / len);
    let mut bounds = Aabb::new_invalid();
    for (k, _) in map.blocks() {
        bounds.merge(&block_aabb(map, k));
    }
    if map.block_count() == 0 {
        return None;
    }
    let ray = Ray::new(v3(origin), v3(d));
    let t0 = bounds.cast_local_ray(&ray, max_distance_m, true)?;
    // The ray leaves the box no later than one diagonal after entering it.
    let t_exit = max_distance_m.min(t0 + bounds.extents().length() + map.voxel_size());
    let s = map.voxel_size();
    let start = [origin[0] + d[0] * t0, origin[1] + d[1] * t0, origin[2] + d[2] * t0];
    let mut v: VoxelIndex = start.map(|c| (c / s).floor() as i32);
    // Nudge the start into the box when it lies on the face.
    for k in 0..3 {
        if d[k] < 0.0 && (start[k] / s).fract() == 0.0 {
            v[k] -= 1;
        }
    }
    let mut step = [0i32; 3];
    let mut t_max = [f32::INFINITY; 3];
    let mut t_delta = [f32::INFINITY; 3];
    for k in 0..3 {
        if d[k] > 0.0 {
            step[k] = 1;
            t_max[k] = t0 + (((v[k] + 1) as f32) * s - start[k]) / d[k];
            t_delta[k] = s / d[k];
        } else if d[k] < 0.0 {
            step[k] = -1;
            t_max[k] = t0 + ((v[k] as f32) * s - start[k]) / d[k];
            t_delta[k] = -s / d[k];
        }
    }
    let mut t = t0;
    let max_steps = 4 * ((t_exit - t0) / s) as usize + 8;
    for _ in 0..max_steps {
        if t > t_exit {
            return None;
        }
        if map.voxel(v).is_some() {
            return Some(RayHit { voxel: v, distance_m: t, point: [origin[0] + d[0] * t, origin[1] + d[1] * t, origin[2] + d[2] * t] });
        }
        let k = if t_max[0] < t_max[1] && t_max[0] < t_max[2] {
            0
        } else if t_max[1] < t_max[2] {
            1
        } else {
            2
        };
        t = t_max[k];
        v[k] += step[k];
        t_max[k] += t_delta[k];
    }
    None
}

/// A k-d tree over the voxel centroids of a set of regions, for "which region is nearest".
pub struct RegionLocator {
    tree: Option<ImmutableKdTree<f32, 3>>,
    owner: Vec<u32>,
}

/// The region nearest a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Id of the region.
    pub region_id: u32,
    /// Distance from the point to the region's nearest voxel centroid, metres.
    pub distance_m: f32,
}

impl RegionLocator {
    /// Indexes the voxels of `regions` (of `map`).
    pub fn new(map: &VoxelMap, regions: &[Region]) -> Self {
        let mut pts = Vec::new();
        let mut owner = Vec::new();
        for r in regions {
            for i in &r.voxels {
                if let Some(v) = map.voxel(*i) {
                    pts.push(map.centroid(*i, v));
                    owner.push(r.id);
                }
            }
        }
        let tree = if pts.is_empty() { None } else { ImmutableKdTree::new_from_slice(&pts).ok() };
        RegionLocator { tree, owner }
    }

    /// The region nearest `p` (metres, world frame), if any region has voxels.
    pub fn nearest(&self, p: [f32; 3]) -> Option<Nearest> {
        let tree = self.tree.as_ref()?;
        let n = tree.query(&p).nearest_one::<SquaredEuclidean<f32>>().execute();
        let id = *self.owner.get(n.item as usize)?;
        Some(Nearest { region_id: id, distance_m: n.distance.max(0.0).sqrt() })
    }
}
